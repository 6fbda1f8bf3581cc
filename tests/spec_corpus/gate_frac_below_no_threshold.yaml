# expect: metrics\.gates\[0\].*needs a threshold
# line: 5
metrics:
  gates:
    - name: near_singular
      signal: s_min_J
      reduction: frac_below
