# expect: \[plant\.dt\].*must divide controller\.dt
# line: 4
plant:
  dt: 0.06
