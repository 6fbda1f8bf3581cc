# expect: controller.base.torque_limit
# line: 5
controller:
  base:
    torque_limit: 0.0
