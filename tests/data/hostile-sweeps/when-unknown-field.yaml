# expect: controller.flavour
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizon: [10]}
gates: [{when: {controller.flavour: spicy}, check: "steps > 0"}]
