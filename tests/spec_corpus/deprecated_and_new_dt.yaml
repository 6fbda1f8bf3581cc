# expect: both 'simulation\.dt' \(deprecated\) and 'controller\.dt' are given
# line: 4
simulation:
  dt: 0.01
controller:
  dt: 0.02
