# expect: \[plant\.dt\].*reduced plant steps at the control period.*leave plant\.dt null
# line: 5
plant:
  model: reduced
  dt: 0.01
