# Preloaded force distribution (README.md, "Constrained GPC"): the paper's incremental GPC on the S
# with every drive force kept >= 5 N in its sign (s_i F_i >= 5 N, signs those of the nominal gravity
# forces at the start pose: [+1, +1, +1, -1]) against screw backlash. The 4 drives move 3 DOF, so
# the internal force n^T F (n spanning the null space of J^T) moves nothing; the input weight acts
# on the rest of u only (controller.constraints.preload.internal_force_weight = 1e-4 relative), so
# tracking is unchanged.
#
#   gpcbench run configs/examples/preload.yaml
#   gpcbench run configs/examples/preload.yaml --set controller.constraints=null    # no preload
#
# Measured: smallest |F_i| over the run 11.75 / 24.38 / 5.008 / 5.000 N (without the preload drives
# 3 and 4 pass through 0.02 and 0.03 N); internal force 15.98 N RMS (0 without); peak position error
# 0.0410 mm and RMS 0.0212 mm with and without the preload; 65 samples with the preload active.
name: preload
description: >-
  Incremental GPC on the paper's S with every drive force kept >= 5 N in its sign (preload through
  the null space of J^T).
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
  increment: continuous          # the paper's form and observer, as configs/paper/incremental.yaml
  observer: {type: triple_integrator}
  constraints:
    preload:
      min_force: 5.0             # s_i F_i >= 5 N; signs: those of the gravity forces at the start
trajectory:
  type: s-curve
  duration: 4.0
  hold: 2.0
simulation:
  sample_time: 0.02
  seed: 0
  steady_state_window: 1.0
