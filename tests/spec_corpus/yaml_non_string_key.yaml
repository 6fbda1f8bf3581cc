# expect: simulation\.1
# line: 4
simulation:
  1: 0.01
