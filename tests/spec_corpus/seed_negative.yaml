# expect: simulation.seed
# line: 4
simulation:
  seed: -1
