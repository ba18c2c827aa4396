# Pour from a bottle into a glass and put the bottle back (thesis §6.2, figs 6.11-6.13).
# Object names are the demonstrator's: `bottle` (grasped, tilted, returned), `glass` (constant).
# Position AND orientation are learned (§6.2.1): upright at the start and end, tilted over the
# glass in the middle. The effector orientation is the tool's (Zora's gripper), see
# docs/tutorial.md ("From the demonstrator's hand to Zora's gripper").
name: pouring
robot: zora
objects:
  - name: bottle               # 5 x 5 x 20 cm (the demonstrator's is 7 cm wide, as wide as Zora's open gripper)
    moving: true
    shape: box
    size: [0.05, 0.05, 0.20]
    mass: 0.2
    colour: [0.2, 0.45, 0.85]
    graspable: true
    at: {position: [0.43, -0.12], stands_on: table, range: {x: [0.40, 0.46], y: [-0.16, -0.10]}}
  - name: glass                # 8 x 8 x 10 cm, as the demonstrator's; its rim is the centre of its top face
    shape: box
    size: [0.08, 0.08, 0.10]
    fixed: true
    avoid: true                # an obstacle of the planner's arm and of the bottle it carries: the bottle pours from over it
    colour: [0.8, 0.8, 0.9]
    # the glass +0.18 to +0.30 m in y and -0.04 to +0.10 m in x from the bottle: inside the demonstrations'
    # offsets (+0.18 to +0.38, -0.06 to +0.14)
    at: {position: [0.46, 0.08], stands_on: table, range: {x: [0.42, 0.50], y: [0.08, 0.14]}}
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

# ---- the simulator (docs/tasks.md)
layout:
  table: {center: [0.65, 0.0], size: [0.56, 1.2, 0.75]}   # a box table in front of Zora: x 0.37-0.93 m, y ±0.6 m
  camera: {eye: [1.2, -0.85, 1.5], target: [0.4, 0.0, 0.95], fov: 50}   # the reproduction GIF
start:
  # beside the bottles, holding the gripper as for the side grasp (approach axis world +x, fingers along world y);
  # a position-only home made Zora swing its wrist through the bottle
  effector: [0.26, -0.20, 0.95]
  orientation: [0.5, 0.5, 0.5, 0.5]
  ik_seed: [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]
success:                                      # thesis §6.2: poured over the glass, bottle back upright where it stood
  metric: min_mouth_radial_m_while_tilted
  all:
    - {no_contact: obstacles}
    - {no_contact: table}                 # the arm never presses on the table (it is in the planner's model too)
    - {no_contact: {with: glass, carried: true}}   # nor the arm or the bottle on the glass (avoid above)
    - {grasped: bottle}
    - tilted_over:
        object: bottle
        point: {mouth: [0.0, 0.0, 0.5]}       # the centre of its top face
        over: glass
        min_tilt_deg: 70
        radius: 0.05                          # m from the glass's axis
        height: [0.0, 0.10]                   # m above its rim
        then_upright_deg: 10
    - {within: {object: bottle, of: start, distance: 0.03, axes: xy, metric: return_error_m}}
demonstrator:
  script: pouring
  demos: 4
  camera: {eye: [0.95, -0.75, 1.38], target: [0.33, -0.08, 0.92], fov: 55}
# ---- reproduction
reproduction:
  method: batch
  steps: 120
  obstacles: {margin: 0.02, sigma: 0.01, alpha: 100.0}
  # the bottle is an obstacle to the arm before the grasp, the hand's spheres free only just before it (without,
  # context 9's first slice went 1.7 cm into the bottle and the finger pushed it away; docs/benchmarks.md "Tasks");
  # its size is the simulated bottle's (5 x 5 x 20 cm) unless settings.extra gives one (docs/new_factor.md)
  factors: [grasp_approach]
