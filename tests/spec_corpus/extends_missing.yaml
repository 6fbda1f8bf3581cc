# expect: extends.*does not exist
# line: 3
extends: no_such_parent.yaml
name: child
