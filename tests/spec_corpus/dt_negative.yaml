# expect: controller.dt
# line: 4
controller:
  dt: -0.01
