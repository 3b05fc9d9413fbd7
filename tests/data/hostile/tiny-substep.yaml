# expect: plant.integrator.substeps
simulation: {sample_time: 0.0001}
plant: {integrator: {substeps: 1000}}
