# expect: mapping
# line: 3
just a string
