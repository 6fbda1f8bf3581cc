# expect: extends.*cycle
extends: extends_cycle_b.yaml
name: a
