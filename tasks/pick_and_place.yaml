# Pick an object and place it at a target (thesis §6.1, figs 6.1-6.7).
# Object names are the demonstrator's (dbnimit.demonstrator): `object` is the moved box, `target`
# the place marker on the table. Reproduced on Zora, whose body differs from the human
# demonstrator's: joint constraints are off (thesis §6.1.2); the relations carry the task.
name: pick_and_place
robot: zora                  # zora | hal | panda | iiwa | xarm6 | point | path/to/robot.urdf
objects:
  - name: object               # carried during the task: a 4 x 4 x 8 cm box (its frame is its centre)
    moving: true
    shape: box
    size: [0.04, 0.04, 0.08]
    mass: 0.1
    colour: [0.2, 0.75, 0.25]
    graspable: true
    # new contexts: drawn inside the offsets to the target the demonstrations teach (+0.28 to +0.38 m in y)
    at: {position: [0.46, -0.17], stands_on: table, range: {x: [0.42, 0.52], y: [-0.22, -0.12]}}
  - name: target               # the place marker on the table, fixed as in the thesis (§6.1.1); its frame on the table top
    shape: box
    size: [0.07, 0.07, 0.002]
    fixed: true
    collides: false            # the gripper may pass through the marker
    colour: [0.9, 0.2, 0.2]
    body_at: [0.0, 0.0, 0.5]
    at: {position: [0.47, 0.16], stands_on: table}
relations:
  # the tool relative to where the object stood at the start: tight at the grasp (about 1/3 in);
  # with the orientation, so the gripper comes down on the object as the demonstrations did and
  # keeps the carried object upright (positions only: the box tips over on release in 6 of 8
  # simulated contexts, docs/tutorial.md)
  - {object: object, reference: initial, frame: world, dims: pose}
  # the tool relative to the target marker: tight at the release and, in z, during the transport
  - {object: target, reference: initial, frame: world, dims: position}
joint_constraints: off       # on: also learn absolute joint angles (thesis §5.2.2; HAL reproductions)
alignment:
  method: dtw                # dtw | ddtw | none (thesis §4.2)
  signals: [effector, object]   # what is compared when aligning
  band: 0.2                  # Sakoe-Chiba band as a fraction of normalised time, or null
kernel:
  bandwidth: 0.02            # Gaussian kernel width in normalised time [0, 1]
  variance_floor:            # smallest variances (squared SI units)
    position: 1.0e-6         # (1 mm)^2
    angle: 0.0685            # (15 deg)^2: a softer orientation keeps Zora on one elbow branch

# ---- the simulator (docs/tasks.md): Zora's table, its start, success, benchmark variants, the demonstrator
layout:
  table: {center: [0.65, 0.0], size: [0.56, 1.2, 0.75]}   # a box table in front of Zora: x 0.37-0.93 m, y ±0.6 m
  camera: {eye: [1.2, -0.85, 1.5], target: [0.4, 0.0, 0.95], fov: 50}   # the reproduction GIF
start:
  effector: [0.42, 0.0, 1.2]                 # the gripper above the table
  ik_seed: [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]    # Zora's shoulder and elbow bent: forearm forward and down
success:                                      # thesis §6.1: placed within 2 cm of the target, resting there
  metric: place_error_m
  all:
    - {no_contact: obstacles}
    - {no_contact: table}                 # the arm never presses on the table (it is in the planner's model too)
    - {grasped: object}
    - {within: {object: object, of: target, distance: 0.02, axes: xy, metric: place_error_m}}
    - {rests_on: {object: object, surface: table, tolerance: 0.01}}
variants:                                     # bench tasks: around a column (fig 6.7), through a U (fig 6.10)
  - name: column
    label: pick_and_place + column (9 cm off the path)
    obstacles: {column: {from: object, to: target, to_offset: [0.0, 0.0, 0.04], offset: 0.09}}
  - name: column6
    label: pick_and_place + column (6 cm, scenes.py)
    obstacles: {column: {from: object, to: target, to_offset: [0.0, 0.0, 0.04]}}
  - name: ushape
    label: pick_and_place + U-shape
    obstacles: {u_shape: {from: object, to: target, to_offset: [0.0, 0.0, 0.04], transport_height: 0.15}}
  - name: shelf
    label: pick_and_place + cluttered shelf (20 boxes and cylinders)
    obstacles: {shelf_clutter: {from: object, to: target, count: 20}}
demonstrator:
  script: pick_and_place      # the scripted HAL demonstrator (dbnimit/demonstrator/scripts/pick_and_place.py)
  demos: 8                    # as many as the thesis recorded
  camera: {eye: [0.95, -0.75, 1.38], target: [0.33, -0.08, 0.92], fov: 55}
# ---- reproduction
reproduction:
  method: batch              # batch | incremental | greedy | astar | fusion
  steps: 100                 # time steps of the learned skill
  obstacles: {margin: 0.04, sigma: 0.005, alpha: 100.0}   # clearance: Zora's spheres under-cover its boxes by mm
  # while the learned grasp holds, the tool turns about the vertical only: the box is put down as upright as it
  # was picked up (without, U-shape plans tilted it 15-17 deg and it fell 2 cm off target; docs/benchmarks.md)
  factors: [upright_carry]
