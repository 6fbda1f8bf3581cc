# expect: extends.*cycle
extends: extends_cycle_a.yaml
name: b
