# expect: tracking.offset_mm
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizon: [10]}
gates: ["tracking.offset_mm < 1"]
