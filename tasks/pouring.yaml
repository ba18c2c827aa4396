# Pour from a bottle into a glass and put the bottle back (thesis §6.2, figs 6.11-6.13).
# Object names are the demonstrator's: `bottle` (grasped, tilted, returned), `glass` (constant).
# Position AND orientation are learned (§6.2.1): upright at the start and end, tilted over the
# glass in the middle. The effector orientation is the tool's (Zora's gripper), see
# docs/tutorial.md ("From the demonstrator's hand to Zora's gripper").
name: pouring
robot: zora
objects:
  - {name: bottle, moving: true}
  - glass
relations:
  # tool vs the bottle where it stood: tight at the grasp and when it is put back (§6.2.1)
  - {object: bottle, reference: initial, frame: object, dims: pose}
  # tool vs the glass: tight while pouring (position and tilt)
  - {object: glass, reference: initial, frame: world, dims: pose}
joint_constraints: off
alignment:
  method: ddtw               # derivatives: the bottle is still until the grasp, whatever its position
  signals: [effector, bottle]
  band: 0.2
kernel:
  bandwidth: 0.01            # the grasp pause is short (about 4 % of the task)
  variance_floor:
    position: 1.0e-6         # (1 mm)^2
    angle: 0.0076            # (5 deg)^2
reproduction:
  method: batch
  steps: 120
  obstacles: {margin: 0.02, sigma: 0.01, alpha: 100.0}
  # the bottle is an obstacle to the arm before the grasp, the hand's spheres free only just before it (without,
  # context 9's first slice went 1.7 cm into the bottle and the finger pushed it away; docs/benchmarks.md "Tasks");
  # its size is the simulated bottle's (5 x 5 x 20 cm) unless settings.extra gives one (docs/new_factor.md)
  factors: [grasp_approach]
