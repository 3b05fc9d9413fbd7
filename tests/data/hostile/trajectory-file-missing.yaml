# expect: trajectory.path
trajectory: {type: file, path: no-such-trajectory.csv}
