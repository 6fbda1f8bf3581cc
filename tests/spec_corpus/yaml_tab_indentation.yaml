# expect: tab
# line: 5
simulation:
  dt: 0.01
	duration: 10.0
