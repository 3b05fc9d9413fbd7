# expect: steady_state_window
simulation: {steady_state_window: 60}
