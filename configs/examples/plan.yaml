# A plan on its own, for `gpcbench plan configs/examples/plan.yaml --out plans`: a long move
# across the workspace with a large rotation (-9 deg to +9 deg), planned with the incremental
# model (k = 3: the minimum-jerk-like quintic 10s^3 - 15s^4 + 6s^5 and continuous drive forces).
# The nonlinearity matters here: planned in one shot on the model frozen at the start
# (--set plan.shrinking=false) the move misses the end by ~70 mm; the shrinking horizon
# (eq. 32) re-composes the model every sample and reaches it within ~1e-3 mm.
#
# The trajectory.csv it writes can be tracked with
#   gpcbench run configs/paper/incremental.yaml \
#       --set "trajectory={type: file, path: plans/<dir>/trajectory.csv, hold: 2.0}"
name: plan-long-rotation
description: >-
  Quadratically-optimal plan (incremental model, N 125 -> 15, 2.5 s) from (-100, -100) mm,
  -9 deg to (100, 100) mm, +9 deg.
robot:
  configuration: vertical
plan:
  start: [-0.10, -0.10, -0.157080]   # [m, m, rad] (-9 deg)
  end: [0.10, 0.10, 0.157080]        # [m, m, rad] (+9 deg)
  duration: 2.5                      # N_max = 125 samples
  min_horizon: 15
  variant: incremental               # k = 3, input u' [N/s]
  shrinking: true
  output_weight: 1.0                 # lambda_y [1/m, 1/rad]
  input_weight: 1.0e-7               # lambda_u [s/N]
  hold: 1.0
simulation:
  sample_time: 0.02
