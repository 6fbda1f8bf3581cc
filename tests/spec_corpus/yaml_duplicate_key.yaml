# expect: controller.dt
# line: 5
controller:
  dt: 0.01
  dt: 0.02
