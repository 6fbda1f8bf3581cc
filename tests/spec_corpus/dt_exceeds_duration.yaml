# expect: controller\.dt\b.*controller\.dt .*must not exceed simulation\.duration
# line: 6
simulation:
  duration: 1.0
controller:
  dt: 2.0
