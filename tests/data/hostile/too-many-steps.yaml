# expect: at most 360000 are supported
simulation: {duration: 7000, sample_time: 0.01, steady_state_window: 1.0}
