# expect: metrics\.gates\[0\].*both op and limit
# line: 5
metrics:
  gates:
    - name: pe
      signal: pe_err
      reduction: p99
      op: "<"
