# expect: controller.damping_options.rtol
# line: 5
controller:
  damping_options:
    rtol: [1.0e-6, 1.0e-8]
