# expect: simulation.dt
# line: 4
simulation:
  dt: fast
