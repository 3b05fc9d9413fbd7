# expect: zip
base: ../../../configs/paper/absolute.yaml
zip: {controller.prediction_horizon: [10, 20], controller.control_horizon: [10]}
