# expect: simulaton.*did you mean 'simulation'
# line: 3
simulaton:
  duration: 10.0
