# The paper's comparison: four independent PSD (discrete PID) loops on the drive coordinates,
# reference through inverse kinematics, same robot, mismatch and trajectory as the GPC configs.
#
# Tuning (default_psd_gains in gpcbench/control/psd.py): effective drive mass ~8 kg, bandwidth 4 Hz
# (omega T ~ 0.5), damping 0.8: K_p = m omega^2 ~ 5.0e3 N/m, T_d = 2 zeta / omega ~ 0.064 s,
# T_i = 4 / omega ~ 0.16 s, N_f = 10. No weights: PSD has no criterion. No gravity feed-forward:
# the integrators take up the weight, as in the classical drive-by-drive structure.
name: paper-psd
description: >-
  Per-drive PSD, K_p=5e3 N/m, T_i=0.16 s, T_d=0.064 s, N_f=10, vertical robot, same mismatch and
  S trajectory as the GPC experiments.
robot:
  configuration: vertical
plant:
  gravity_model_error: -0.10     # the controller's gravity model is 10 % low (static mismatch)
  friction: {coulomb: 0.0, viscous: 20.0, stiction: 0.0}   # viscous only: see README "Coulomb friction"
  encoders: {counts_per_rev: 2000, zero_offsets: [0, 0, 0, 0], noise: 0.0}
  external_force: [0, 0, 0]
  integrator: {method: rk4, substeps: 10}
controller:
  type: psd
  gain: 5000.0          # K_p [N/m]
  integral_time: 0.16
  derivative_time: 0.064
  derivative_filter: 10.0
trajectory:
  type: s-curve
  duration: 4.0
  hold: 2.0
simulation:
  sample_time: 0.02
  seed: 0
  steady_state_window: 1.0
