# The constrained GPC over the drive-force limit on the fast S (configs/examples/constrained-fast-s.yaml:
# 1 s S that needs 39.5 N; the plant's limit is the constraint's). 2 variants x 5 limits = 10 runs of
# 3 s simulated each (about 2 s in all).
#
#   gpcbench sweep configs/sweeps/constrained-limit.yaml
#
# The gates are the point of constraints: whatever the limit, the constrained GPC never leaves the
# workspace (all 150 samples run), never exceeds the limit and never leaves clipping to the plant.
name: constrained-limit
description: >-
  Absolute and incremental constrained GPC on the fast S with the drives limited to 28..36 N:
  every run completes, no commanded force exceeds the limit, the plant never clips.
base: ../examples/constrained-fast-s.yaml
set:
  controller.constraints.drive_force_rate_max: null
  simulation.safety.max_tracking_error: 0.1   # 28 N cannot follow the fast S within the default 50 mm
zip:
  controller.constraints.drive_force_max: [28.0, 30.0, 32.0, 34.0, 36.0]
  simulation.safety.max_drive_force: [28.0, 30.0, 32.0, 34.0, 36.0]
grid:
  controller.variant: [absolute, incremental]
gates:
  - name: constrained GPC never leaves the workspace (every sample runs)
    check: steps == 150
  - name: the limit is never exceeded
    check: constraints.max_violation_N == 0
  - name: the plant never clips
    check: effort.saturated_steps == 0
