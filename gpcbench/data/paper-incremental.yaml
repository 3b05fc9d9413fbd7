# The paper's Fig. 6 experiment: incremental GPC (N = 10, Nu = 9, No = 1) on the S trajectory.
#
# Weight scaling. The paper's Delta-lambda_u = 1e-6 has no units (gpc.md §5.5). Here everything is
# SI: outputs in m and rad, the GPC input u' (time derivative of the drive force) in N/s, and the
# weights are the square-root weights of the criterion ||Qy (y - w)||^2 + ||Qu u'||^2 with
# lambda_y = 1 /m. Measured on this plant (N = 10): lambda_u = 1e-6 s/N (the paper's number read
# in SI) ends in a limit cycle of ~1.5 mm; 3e-6 is stable but close to it; 5e-6 tracks the S within
# 0.05 mm; 3e-5 is smooth but lags (0.2 mm), because penalising u' = dF/dt slows the force changes
# the trajectory needs. 5e-6 s/N is the compromise used here.
#
# Model form and observer: the paper's (the continuous increment u' held over the sample, and a
# model-free Kalman filter of [y, y', y'']). The defaults elsewhere are increment: discrete and
# observer: model (README "The observer"): on this case they give 0.045 mm peak instead of 0.041 mm,
# with three times the delay margin (10.4 ms instead of 3.7 ms).
name: paper-incremental
description: >-
  Incremental GPC, N=10, Nu=9, No=1, lambda_u=5e-6 s/N (SI), vertical robot, gravity model 10 % low
  and viscous drive friction: the steady-state error converges to zero (paper Fig. 6).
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
  variant: incremental
  prediction_horizon: 10
  control_horizon: 9
  insensitivity_horizon: 1
  output_weight: 1.0             # lambda_y [1/m, 1/rad]
  input_weight: 5.0e-6           # lambda_u [s/N] on u' (SI; see the header)
  inputs: drives
  linearization: difference
  discretization: {method: series, order: 12}
  increment: continuous          # the paper's u' = dF/dt held over the sample (eqs. 18-22)
  observer: {type: triple_integrator}
trajectory:
  type: s-curve
  duration: 4.0
  hold: 2.0
simulation:
  sample_time: 0.02
  seed: 0
  steady_state_window: 1.0
