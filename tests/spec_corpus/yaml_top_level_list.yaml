# expect: mapping
# line: 3
- simulation
- controller
