# expect: single document|invalid YAML
# line: 4
name: a
---
name: b
