# expect: controller.delay
# line: 4
controller:
  delay: 2
