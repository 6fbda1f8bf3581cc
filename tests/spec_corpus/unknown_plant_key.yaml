# expect: plant\.integrater.*did you mean 'integrator'
# line: 4
plant:
  integrater: rk4
