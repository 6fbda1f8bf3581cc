# expect: tab
# line: 5
controller:
  dt: 0.01
	delay: 1
