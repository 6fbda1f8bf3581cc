# expect: simulaton.*did you mean 'simulation'
# line: 3
simulaton:
  dt: 0.01
