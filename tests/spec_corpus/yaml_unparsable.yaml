# expect: invalid YAML
# line: 4
controller:
  dt: [0.01, 0.02
  delay: 1
