# expect: controller.dt
# line: 4
controller:
  dt: fast
