# expect: guidance.orbit.cruise_speed
# line: 5
guidance:
  orbit:
    cruise_speed: -0.1
