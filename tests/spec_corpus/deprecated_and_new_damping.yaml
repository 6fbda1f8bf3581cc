# expect: both 'integrator\.name' \(deprecated\) and 'controller\.damping' are given
# line: 6
controller:
  damping: explicit
integrator:
  name: imex_euler
