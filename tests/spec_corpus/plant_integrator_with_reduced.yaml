# expect: \[plant\.integrator\].*reduced plant has no integrator
# line: 5
plant:
  model: reduced
  integrator: rk4
