# expect: controller.base.gains.D
# line: 6
controller:
  base:
    gains:
      D: -2.0
