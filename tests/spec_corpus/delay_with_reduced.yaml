# expect: \[controller\.delay\].*reduced plant.*no held command to delay
# line: 6
plant:
  model: reduced
controller:
  delay: 1
