# expect: trajectory
trajectory: {type: spiral}
