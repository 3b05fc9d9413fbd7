# expect: control_horizon (10) must not exceed prediction_horizon (5)
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizon: [10, 5]}
