# expect: plant.integrator
# line: 5
plant:
  backend: mujoco
  integrator: rk45
