# Plan around an obstacle, then track the plan on the mismatched plant (issue 16): the plan of
# configs/examples/plan-obstacle.yaml (a bar across the straight line, footprint 56.6 mm kept 5 mm
# clear) as the reference of the paper's incremental GPC, with the plant mismatch of
# configs/paper/incremental.yaml (gravity model 10 % low, viscous friction). The true platform's
# clearance is at least the planned clearance minus the peak tracking error (tests).
name: plan-obstacle-track
description: >-
  The obstacle plan of configs/examples/plan-obstacle.yaml tracked by incremental GPC (N=10, Nu=9,
  No=1, lambda_u=5e-6 s/N), gravity model 10 % low and viscous drive friction.
robot:
  configuration: vertical
plant:
  gravity_model_error: -0.10     # the controller's gravity model is 10 % low (static mismatch)
  friction: {coulomb: 0.0, viscous: 20.0, stiction: 0.0}
  encoders: {counts_per_rev: 2000, zero_offsets: [0, 0, 0, 0], noise: 0.0}
  external_force: [0, 0, 0]
  integrator: {method: rk4, substeps: 10}
controller:
  type: gpc
  variant: incremental
  prediction_horizon: 10
  control_horizon: 9
  insensitivity_horizon: 1
  output_weight: 1.0             # lambda_y [1/m, 1/rad]
  input_weight: 5.0e-6           # lambda_u [s/N] on u' (SI), as configs/paper/incremental.yaml
  inputs: drives
  linearization: difference
  discretization: {method: series, order: 12}
plan:
  start: [-0.08, -0.08, 0.0]         # as configs/examples/plan-obstacle.yaml
  end: [0.08, 0.08, 0.087266]
  duration: 2.5
  min_horizon: 15
  variant: incremental
  output_weight: 1.0
  input_weight: 1.0e-7
  hold: 1.0
  obstacles:
    - {type: box, center: [0.0, 0.0], size: [0.06, 0.016], angle: -0.785398}
  clearance: 0.005
  drive_force_max: 40.0
trajectory:
  type: planned
  hold: 2.0                      # simulate 2 s at the end pose (steady state)
simulation:
  sample_time: 0.02
  seed: 0
  steady_state_window: 1.0
