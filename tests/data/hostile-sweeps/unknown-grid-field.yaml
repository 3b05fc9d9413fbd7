# expect: controller.prediction_horizonn
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizonn: [10, 20]}
