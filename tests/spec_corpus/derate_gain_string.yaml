# expect: controller.base.derate.gain
# line: 6
controller:
  base:
    derate:
      gain: "yes"
