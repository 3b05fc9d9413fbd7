# expect: insensitivity_horizon (10) must be less than prediction_horizon (10)
controller: {type: gpc, prediction_horizon: 10, insensitivity_horizon: 10}
