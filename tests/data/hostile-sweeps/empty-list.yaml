# expect: empty
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizon: []}
