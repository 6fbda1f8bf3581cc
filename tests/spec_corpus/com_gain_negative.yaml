# expect: controller.com.K
# line: 5
controller:
  com:
    K: -0.5
