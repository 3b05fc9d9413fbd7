# The constrained GPC (README.md, "Constrained GPC") on the fast S: configs/paper/incremental.yaml
# with the S in 1 s, which needs 39.5 N on a drive, and the drives limited to 32 N (the plant clips
# there too) and 300 N/s. The limits are constraints of the GPC solve (a dual active-set QP on the
# QR factor -- DAQP, checked against the KKT conditions, Goldfarb-Idnani as fallback -- warm-started
# from the previous sample): the controller plans within them instead of being clipped.
#
#   gpcbench run configs/examples/constrained-fast-s.yaml                                   # constrained
#   gpcbench run configs/examples/constrained-fast-s.yaml --set controller.constraints=null # clipped
#
# Measured (this config; peak position error, drive forces, saturated = clipped samples):
#   clipped (constraints=null)       safety stop at 52.1 mm (diverging), 55 samples clipped
#   constrained, 32 N + 300 N/s      completed, peak 13.94 mm, max |F| 32.0 N, 0 clipped, max rate
#                                    violation 0, steady state 0.0007 mm (offset-free), <= 18 iterations
#   constrained, 32 N (no rate)      completed, peak 13.94 mm
#   absolute variant (paper weights, --set controller.variant=absolute controller.input_weight=3e-5
#   controller.control_horizon=10 controller.insensitivity_horizon=0): clipped 17.08 mm (32 samples
#   clipped), constrained 17.36 mm with the rate limit (16.56 mm without it), 0 clipped.
# The win is no windup, no divergence and the limit never exceeded. What the physics allows within
# 32 N is 4.27 mm (a force sequence for the whole run on the plant itself, rotation error <= 1 mrad:
# tests/support/reachable.py); issue 13's ~16.5 mm was a GPC prototype's. The gap is the controller's:
# its model (gravity 10 % low, no friction) and its 0.2 s preview.
name: constrained-fast-s
description: >-
  Incremental GPC on the fast S (1 s, needs 39.5 N) with the drives limited to 32 N and 300 N/s,
  as constraints of the solve.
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
    drive_force_max: 32.0        # |F_i| <= 32 N on every drive (the plant's limit below)
    drive_force_rate_max: 300.0  # |F_i(k) - F_i(k-1)| / t_s <= 300 N/s
trajectory:
  type: s-curve
  duration: 1.0                  # the fast S: needs 39.5 N unconstrained
  hold: 2.0
simulation:
  sample_time: 0.02
  seed: 0
  steady_state_window: 1.0
  safety: {max_drive_force: 32.0}
