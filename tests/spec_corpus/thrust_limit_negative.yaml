# expect: controller.base.thrust_limit
# line: 5
controller:
  base:
    thrust_limit: -1.0
