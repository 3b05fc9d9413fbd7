# expect: no-such-config.yaml
base: no-such-config.yaml
grid: {controller.prediction_horizon: [10]}
