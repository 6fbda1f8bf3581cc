# expect: \[controller\.dt\].*written as the deprecated 'simulation\.dt'
# line: 4
simulation:
  dt: -0.01
