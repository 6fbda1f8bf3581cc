# expect: controller.base.gains.K
# line: 6
controller:
  base:
    gains:
      K: [2.0, 2.0]
