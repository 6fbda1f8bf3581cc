# expect: \[plant\.backend\].*reduced plant has no backend
# line: 5
plant:
  model: reduced
  backend: mujoco
