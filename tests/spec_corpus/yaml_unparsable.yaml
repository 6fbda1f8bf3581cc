# expect: invalid YAML
# line: 4
simulation:
  dt: [0.01, 0.02
  duration: 10.0
