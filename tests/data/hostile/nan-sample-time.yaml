# expect: simulation.sample_time
simulation: {sample_time: .nan}
