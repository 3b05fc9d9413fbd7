# expect: tracking.position_max_mm <<
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizon: [10]}
gates: ["tracking.position_max_mm << 1"]
