# expect: min_horizon (2) must exceed the model order k = 2
plan: {min_horizon: 2}
