# Bus rate damping against the step under the legacy explicit integrator. The bus damping mode
# has mu = D / I_bus (I_bus = 0.01554 kg m^2), so explicit Euler is stable only below
# dt* = 2 I_bus / D, i.e. for dt * D below about 0.031 N m s^2. Measured on 150 s runs
# (peak dt * mu_max / ripple lag-1 / bus pointing error p99 [deg]):
#
#            dt 0.03                dt 0.02                dt 0.01
#   D = 1    1.93 / +1.00 / 0.003   1.29 / +1.00 / 0.002   0.64 / +1.00 / 0.001
#   D = 2    3.86 / -0.80 / 5.0     2.57 / -0.45 / 1.6     1.29 / +1.00 / 0.002
#   D = 4    7.72 / -0.81 / 12.8    5.15 / -0.59 / 7.6     2.57 / +0.48 / 1.5
#
# Every case past 2 loses pointing (1.5-12.8 deg against 0.001-0.003 deg below), and raising
# the bus damping, the obvious lever, makes it worse (docs/seed_diagnosis.md). The ripple
# verdict reads period-2 in exactly the five cases past the limit: where the signal's own
# dominant lag-1 is ambiguous (-0.45, +0.48 at dt mu = 2.57) its per-step jumps alternate.
#
#   breve campaign specs/campaigns/gain_dt_sweep.yaml --out runs/gain_dt_sweep
name: gain_dt_sweep
description: >
  Bus damping gain D against dt under explicit Euler: where the period-2 boundary dt* = 2/mu_max lies.
base: ../legacy_explicit.yaml
overrides:
  - simulation.duration=150
  - simulation.termination=duration
  - controller.damping=explicit
grid:
  controller.base.gains.D: [1, 2, 4]
  controller.dt: [0.03, 0.02, 0.01]
