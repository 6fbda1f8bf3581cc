# expect: simulation.dt
# line: 5
simulation:
  dt: 0.01
  dt: 0.02
