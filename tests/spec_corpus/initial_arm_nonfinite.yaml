# expect: robot\.initial_arm\[2\]
# line: 4
robot:
  initial_arm: [0.0, -1.57, .nan, -1.57, -1.57, 0.0]
