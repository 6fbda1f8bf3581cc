# expect: robot.model
# line: 4
robot:
  model: 5
