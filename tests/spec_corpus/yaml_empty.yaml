# expect: empty
# line: 1

