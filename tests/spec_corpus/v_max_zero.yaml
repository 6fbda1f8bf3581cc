# expect: controller.v_max
# line: 4
controller:
  v_max: 0
