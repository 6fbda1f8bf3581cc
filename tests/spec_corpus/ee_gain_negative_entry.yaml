# expect: controller.ee.gains.K_pos
# line: 6
controller:
  ee:
    gains:
      K_pos: [20.0, -1.0, 20.0]
