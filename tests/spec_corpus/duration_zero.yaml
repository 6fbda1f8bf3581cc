# expect: simulation.duration
# line: 4
simulation:
  duration: 0
