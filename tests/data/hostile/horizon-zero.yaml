# expect: controller.prediction_horizon
controller: {type: gpc, prediction_horizon: 0}
