# expect: gridd
base: ../../../configs/paper/absolute.yaml
gridd: {controller.prediction_horizon: [10]}
