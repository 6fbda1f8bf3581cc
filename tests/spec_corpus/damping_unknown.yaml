# expect: \[controller\.damping\].*'explicit', 'implicit', 'implicit_pd' or 'explicit_substeps'
# line: 4
controller:
  damping: rk4
