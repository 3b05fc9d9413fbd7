# expect: plant.friction.coloumb: unknown key
plant:
  friction: {coloumb: 3}
