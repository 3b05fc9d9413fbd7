# expect: control_horizon (11) must not exceed prediction_horizon (10)
controller: {type: gpc, prediction_horizon: 10, control_horizon: 11}
