# expect: at most 360000 are supported
simulation: {duration: 100000}
