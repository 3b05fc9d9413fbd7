# expect: plan.min_horizon (60) must not exceed plan.max_horizon (50 samples)
plan: {max_horizon: 50, min_horizon: 60}
