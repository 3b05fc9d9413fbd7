# expect: stiction (1.0) must be 0 or >= coulomb (3.0)
plant: {friction: {coulomb: 3.0, stiction: 1.0}}
