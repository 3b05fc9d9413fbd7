# expect: controller.prediction_horizon: unknown key
controller: {type: psd, prediction_horizon: 10}
