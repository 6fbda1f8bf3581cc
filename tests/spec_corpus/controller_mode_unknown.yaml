# expect: controller.mode
# line: 4
controller:
  mode: joint_space
