# expect: simulation.dt
# line: 4
simulation:
  dt: -0.01
