# expect: base
grid: {controller.prediction_horizon: [10]}
