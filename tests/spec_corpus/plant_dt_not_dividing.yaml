# expect: \[plant\.dt\].*plant\.dt \(0\.007 s\) must divide controller\.dt \(0\.03 s\)
# line: 6
controller:
  dt: 0.03
plant:
  dt: 0.007
