# The paper's Fig. 5 experiment: absolute GPC (N = 10, Nu = 10, No = 0) on the S trajectory.
#
# Weight scaling. The paper's lambda_u = 1e-6 has no units (README.md, "Weights are SI"). Here
# everything is SI: outputs in m and rad, inputs in N, and the weights are the square-root weights
# of the criterion ||Qy (y - w)||^2 + ||Qu u||^2 with lambda_y = 1 /m. lambda_u = 1e-6 /N (the
# paper's number read in SI) is a near-deadbeat controller that goes unstable once there is any
# mismatch; measured on this plant, 1e-5 /N already ends in a limit cycle (internal force ~6 N, 4
# mrad), and 3e-5 /N is the smallest round value that is stable. The absolute algorithm penalises u
# itself (the force beyond the gravity feed-forward), so a static mismatch leaves an offset: the
# paper's "steady state error is evident".
name: paper-absolute
description: >-
  Absolute GPC, N=10, Nu=10, No=0, lambda_u=3e-5 /N (SI), vertical robot, gravity model 10 % low
  and viscous drive friction: a steady-state offset remains (paper Fig. 5).
robot:
  configuration: vertical
plant:
  gravity_model_error: -0.10     # the controller's gravity model is 10 % low (static mismatch)
  friction: {coulomb: 0.0, viscous: 20.0, stiction: 0.0}   # viscous only: see README "Coulomb friction"
  encoders: {counts_per_rev: 2000, zero_offsets: [0, 0, 0, 0], noise: 0.0}
  external_force: [0, 0, 0]
  integrator: {method: rk4, substeps: 10}
controller:
  type: gpc
  variant: absolute
  prediction_horizon: 10
  control_horizon: 10
  insensitivity_horizon: 0
  output_weight: 1.0             # lambda_y [1/m, 1/rad]
  input_weight: 3.0e-5           # lambda_u [1/N] (SI; see the header)
  inputs: drives
  linearization: difference
  discretization: {method: series, order: 12}
trajectory:
  type: s-curve
  duration: 4.0
  hold: 2.0
simulation:
  sample_time: 0.02
  seed: 0
  steady_state_window: 1.0
