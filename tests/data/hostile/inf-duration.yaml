# expect: simulation.duration
simulation: {duration: .inf}
