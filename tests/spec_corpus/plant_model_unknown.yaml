# expect: plant.model
# line: 4
plant:
  model: rigid
