# expect: simulation.termination
# line: 4
simulation:
  termination: never
