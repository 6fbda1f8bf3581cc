# expect: \[controller\.damping\].*written as the deprecated 'integrator\.name'.*got 'rk4'
# line: 4
integrator:
  name: rk4
