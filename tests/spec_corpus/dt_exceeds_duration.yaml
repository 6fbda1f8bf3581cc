# expect: simulation\b.*dt .*must not exceed duration
# line: 3
simulation:
  dt: 2.0
  duration: 1.0
