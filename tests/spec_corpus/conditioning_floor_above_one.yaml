# expect: controller.conditioning.floor
# line: 5
controller:
  conditioning:
    floor: 1.5
