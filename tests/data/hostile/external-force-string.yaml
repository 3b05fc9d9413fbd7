# expect: plant.external_force
plant: {external_force: "5 N"}
