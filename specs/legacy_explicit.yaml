# The seed system's legacy step: forward Euler on the reduced velocity at dt = 0.03 s, on the
# seed's own plant (plant.model: reduced: the controller's discretised loop plays the robot).
# specs/legacy_truth.yaml flies the same law on the multibody plant: it ripples there too.
#
# On our robot this reproduces the period-2 ripple of the bus rate of the seed diagnosis
# (docs/seed_diagnosis.md): the bus damping mode has mu = D_b / I_bus = 2 / 0.01554 = 128.7 1/s,
# so dt * mu_max = 3.86 > 2 (the seed: 3.84), a growing period-2 that the reaction-wheel torque
# limit bounds into a sustained limit cycle instead of a divergence.
#
# What was tuned, and why (only what the seed leaves free):
# - controller.ee.gains.D_rot = 0.01 N m s (default 0.2) and K_rot = 0.1 N m: the light wrist
#   (smallest M_breve eigenvalue 1.8e-4) makes camera-orientation damping the stiffest mode of
#   all; at the default it would cross first (dt mu = 33) and the run would diverge. At 0.01 its
#   rate is 56 1/s (dt mu = 1.67 < 2), so the bus mode is the one past the limit, as in the seed.
# - controller.ee.gains.D_pos = 1.0 N s/m (default 10) for the same reason (rate 19 1/s).
# - controller.base.torque_limit = 0.05 N m (inherited from the idealised bus of
#   specs/inspection_ideal.yaml): reaction wheels saturate; without it
#   the same crossing diverges within seconds.
# The bus gains stay at the seed's K = D = 2 (controller.base.derate.gain false).
# - guidance.orbit.max_acceleration = null: the seed's reference flew at cruise everywhere (no
#   speed profile), so this spec reproduces it bit for bit (a test pins its hashes).
extends: inspection_ideal.yaml
name: legacy_explicit
plant:
  model: reduced
guidance:
  orbit:
    max_acceleration: null
controller:
  damping: explicit
  gains: spec  # the seed's diagonal gains (specs/inspection.yaml flies controller.gains: auto)
  base:
    gains: {K: 2.0, D: 2.0}
    derate: {gain: false}
  ee:
    gains:
      K_rot: 0.1
      D_pos: 1.0
      D_rot: 0.01
