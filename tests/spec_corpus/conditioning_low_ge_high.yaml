# expect: controller\.conditioning\b.*low .*must be below high
# line: 4
controller:
  conditioning:
    low: 0.05
    high: 0.05
