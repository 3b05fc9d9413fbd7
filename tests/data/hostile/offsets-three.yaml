# expect: plant.encoders.zero_offsets
plant: {encoders: {zero_offsets: [0, 0, 0]}}
