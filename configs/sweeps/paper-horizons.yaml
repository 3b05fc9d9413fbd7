# Horizons and input weight of state-space GPC on the paper's S trajectory (configs/paper/incremental.yaml:
# vertical robot, gravity model 10 % low, viscous friction).
#
# 2 variants x 3 prediction horizons x 2 input weights = 12 runs of 6 s simulated each. The control
# horizon defaults to N (null) and the insensitivity horizon is 0, so Nu <= N and No < N hold for every N.
#
#   gpcbench sweep configs/sweeps/paper-horizons.yaml --dry-run      # list the 12 variants
#   gpcbench sweep configs/sweeps/paper-horizons.yaml                 # run them on every CPU
#   gpcbench sweep configs/sweeps/paper-horizons.yaml --shard 1/4     # one CI matrix job
name: paper-horizons
description: >-
  Absolute and incremental GPC over N in {10, 15, 20} and lambda_u in {3e-5, 1e-4}: incremental GPC
  is offset-free under the static gravity mismatch for every horizon and weight, absolute GPC keeps an
  offset, and every variant tracks the S curve to within 2 mm without saturating a drive.
base: ../paper/incremental.yaml
set:
  controller.control_horizon: null      # Nu = N
  controller.insensitivity_horizon: 0   # No = 0 < N
grid:
  controller.variant: [absolute, incremental]
  controller.prediction_horizon: [10, 15, 20]
  controller.input_weight: [3.0e-5, 1.0e-4]
gates:
  - name: incremental GPC is offset-free
    when: {controller.variant: incremental}
    check: tracking.steady_state_position_mm < 0.01
  - name: absolute GPC keeps an offset (paper Fig. 5)
    when: {controller.variant: absolute}
    check: tracking.steady_state_position_mm > 0.05
  - name: S-curve tracking error bounded
    check: tracking.position_max_mm < 2.0
  - name: no drive saturation
    check: effort.saturated_steps == 0
  - name: run completed every sample
    check: steps == 300
