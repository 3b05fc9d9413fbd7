# Plan, then track: the quadratically-optimal trajectory of the paper's §3.3 (eqs. 31-32) as the
# reference of the paper's incremental GPC (Fig. 6 settings).
#
# The plan runs GPC on the *nominal* robot model (it knows nothing of the plant's mismatch) from
# plan.start at rest to plan.end, with N = N_max and N_o = N - k: only the last k = 2 planned poses
# and every input of the horizon are weighted, a soft terminal constraint plus minimum input
# energy. The horizon shrinks N = 100, 99, ..., 12 and the model is re-composed every sample, so
# the end is reached at N_max (2 s) within ~1e-6 mm. With the default plan.arrival: smooth the
# progress follows 10s^3 - 15s^4 + 6s^5 and the acceleration is zero into the hold; arrival: paper
# gives the paper's 3s^2 - 2s^3 (within 0.7 %), whose acceleration steps at the end. `trajectory: {type: planned}` plans this when the run starts; `gpcbench plan` writes
# the same samples to trajectory.csv (usable as `trajectory: {type: file, path: ...}`).
#
# The tracker is the paper's incremental GPC with the weights of configs/paper/incremental.yaml
# (N = 10, Nu = 9, No = 1, lambda_u = 5e-6 s/N in SI) and the same plant mismatch: gravity model
# 10 % low and viscous drive friction. Measured (simulate_experiment, 2026-12-15): peak position
# error 0.093 mm during the 160 mm move (0.15 mm with plan.arrival: paper), steady state 0.0005 mm
# at the end pose (under one encoder count). With lambda_u = 3e-5 s/N, which that file calls laggy,
# the peak is 0.55 mm.
name: plan-and-track
description: >-
  Shrinking-horizon quadratically-optimal plan (absolute model, N 100 -> 12, 2 s, large move with
  5 deg rotation) tracked by incremental GPC (N=10, Nu=9, No=1, lambda_u=5e-6 s/N), gravity model
  10 % low and viscous drive friction.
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
  start: [-0.08, -0.08, 0.0]     # [m, m, rad], at rest
  end: [0.08, 0.08, 0.087266]    # [m, m, rad] (5 deg)
  duration: 2.0                  # N_max = duration / sample_time = 100 samples
  min_horizon: 12                # N_min (paper: k < N_min < ~20)
  variant: absolute              # k = 2; arrival smooth (default): 10s^3 - 15s^4 + 6s^5 (paper: 3s^2 - 2s^3)
  shrinking: true                # eq. (32); false = one shot on the model frozen at the start
  output_weight: 1.0             # lambda_y [1/m, 1/rad] on the last k poses
  input_weight: 1.0e-7           # lambda_u [1/N] on every input: the end constraint is effectively hard
  hold: 1.0                      # rest at the end pose after N_max [s]
trajectory:
  type: planned
  hold: 2.0                      # simulate 2 s at the end pose (steady state)
simulation:
  sample_time: 0.02
  seed: 0
  steady_state_window: 1.0
