# expect: \[controller\.dt\].*must not exceed simulation\.duration.*written as the deprecated 'simulation\.dt'
# line: 5
simulation:
  duration: 1.0
  dt: 2.0
