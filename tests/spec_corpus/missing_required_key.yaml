# expect: metrics.gates[0].signal
# line: 5
metrics:
  gates:
    - name: only_name
      reduction: max
