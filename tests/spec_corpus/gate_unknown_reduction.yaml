# expect: metrics\.gates\[0\]\.reduction
# line: 7
metrics:
  gates:
    - name: pe
      signal: pe_err
      reduction: median
