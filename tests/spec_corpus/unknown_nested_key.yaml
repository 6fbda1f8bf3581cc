# expect: controller\.base\.gains\.Kp.*did you mean 'K'
# line: 6
controller:
  base:
    gains:
      Kp: 1.0
