# expect: exceeds the supported maximum
controller: {type: gpc, prediction_horizon: 100000000, control_horizon: 1}
