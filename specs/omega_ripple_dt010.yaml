# The seed's causal test: the legacy explicit step below its stability limit. At dt = 0.01 s the
# bus damping mode gives dt * mu_max = 1.29 < 2 (the seed: 1.28): the ripple must be absent.
extends: legacy_explicit.yaml
name: omega_ripple_dt010
controller:
  dt: 0.01
