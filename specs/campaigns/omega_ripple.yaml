# The seed's causal test as a campaign, on the seed's reduced plant: the legacy explicit step at
# dt 0.03 s (dt * mu_max = 3.86, past the explicit limit 2) against the same step below it (dt
# 0.01 s: 1.29) and against implicit damping at both steps. Only (0.03, explicit) may show the period-2 ripple (ripple lag-1
# measured -0.80 here, the seed's -0.92; bus pointing error p99 5.0 deg against 0.007 deg under
# IMEX); the other three read +1.00.
#
#   breve campaign specs/campaigns/omega_ripple.yaml --out runs/omega_ripple
#
# Shortened to 150 s of the mission (the ripple has settled into its wheel-limited cycle by
# 100 s; the full orbit takes ~1200 s): about 25 s of CPU for the four cases, 14 s of wall
# time on 2 workers here.
name: omega_ripple
description: >
  Causal test of the period-2 ripple: explicit vs IMEX Euler, above and below dt* = 2/mu_max.
base: ../legacy_explicit.yaml
overrides:
  - simulation.duration=150
  - simulation.termination=duration
grid:
  controller.dt: [0.03, 0.01]
  controller.damping: [explicit, implicit]
