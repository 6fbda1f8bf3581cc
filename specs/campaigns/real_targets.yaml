# Acceptance on targets we did not make: the three NASA 3D Resources models shipped in
# specs/targets/ (TDRS, Kepler, Juno) and a box with a cylinder made the way a new user makes one
# (specs/targets/make_box_cylinder.py), each at the reference satellite's size (3.5 m longest
# extent, re-centred), with the inward and the scan aim. The helix's turns and the tilt of its
# axis are planned for each target (guidance.orbit.revolutions and tilt: auto,
# breve.guidance.plan): the fewest turns, about z or the axis tilted 90 deg, whose planned camera
# poses are predicted to cover 0.99 of the visible area. Run from the repository's root (the mesh
# paths are relative to the working directory):
#
#   breve campaign specs/campaigns/real_targets.yaml --out runs/real_targets
#
# The README's table ("Real targets") gives each case's gates, the planned turns and the
# predicted against the flown time to the coverage gate; tests/scenarios/test_real_target_campaign.py
# flies it.
name: real_targets
description: >
  Real satellite models and a user-made target at 3.5 m, inward and scan aim, turns planned from the target.
base: ../inspection_ideal.yaml
overrides:
  - target.recentre=true
  - target.size=3.5
  - guidance.orbit.revolutions=auto
  - guidance.orbit.tilt=auto
grid:
  target.mesh: [specs/targets/tdrs.stl, specs/targets/kepler_v009.stl, specs/targets/Juno.stl,
                specs/targets/box_cylinder.stl]
  guidance.camera.aim: [inward, scan]
