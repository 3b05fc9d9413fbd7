# expect: simulation.sample_time
simulation: {sample_time: -0.02}
