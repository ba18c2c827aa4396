# Drop a can into an open bin: not a thesis task. The bin is one rigid body of five boxes (shape: compound),
# so it collides as a bin, not as its hull; success is the can inside the bin, resting on its floor.
name: can_into_bin
robot: zora                  # one file for every robot: dbnimit demo/learn/reproduce --robot panda
objects:
  - name: can                  # a 5 cm wide, 10 cm tall cylinder the gripper holds from above
    moving: true
    shape: cylinder
    size: [0.05, 0.05, 0.10]
    mass: 0.1
    colour: [0.8, 0.15, 0.15]
    graspable: true
    at: {position: [0.46, -0.17], stands_on: table, range: {x: [0.42, 0.50], y: [-0.22, -0.12]}}
  - name: bin                  # 16 x 16 x 8 cm, 1 cm walls and floor; parts in units of its size
    shape: compound
    size: [0.16, 0.16, 0.08]
    parts:
      - {center: [0.0, 0.0, -0.4375], size: [1.0, 1.0, 0.125]}        # the floor
      - {center: [0.46875, 0.0, 0.0], size: [0.0625, 1.0, 1.0]}       # the walls
      - {center: [-0.46875, 0.0, 0.0], size: [0.0625, 1.0, 1.0]}
      - {center: [0.0, 0.46875, 0.0], size: [1.0, 0.0625, 1.0]}
      - {center: [0.0, -0.46875, 0.0], size: [1.0, 0.0625, 1.0]}
    fixed: true
    avoid: true                # its floor and walls are obstacles of the planner's scene too
    colour: [0.35, 0.55, 0.85]
    at: {position: [0.47, 0.14], stands_on: table, range: {x: [0.45, 0.49], y: [0.12, 0.16]}}
relations:
  - {object: can, reference: initial, frame: world, dims: pose}       # the tool vs the can where it stood
  - {object: bin, reference: initial, frame: world, dims: position}   # the tool vs the bin
alignment: {method: dtw, signals: [effector, can], band: 0.2}
kernel:
  bandwidth: 0.02
  variance_floor: {position: 1.0e-6, angle: 0.0685}
reproduction:
  method: batch
  steps: 100
  obstacles: {margin: 0.04, sigma: 0.005, alpha: 100.0}
  factors: [upright_carry]
layout:
  table: {center: [0.65, 0.0], size: [0.56, 1.2, 0.75]}
  camera: {eye: [1.2, -0.85, 1.5], target: [0.4, 0.0, 0.95], fov: 50}
start:
  effector: [0.42, 0.0, 1.2]
  ik_seed: {zora: [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]}   # a seed per robot; a robot without one starts from its profile
success:
  metric: can_inside_error_m
  all:
    - {no_contact: obstacles}
    - {grasped: can}
    - {inside: {object: can, of: bin}}
    - {rests_on: {object: can, surface: bin, tolerance: 0.01}}
    - {upright: {object: can, max_deg: 10, when: end}}
demonstrator:
  demos: 6
  duration: [10.0, 14.0]
  time_warp: 0.3
  jitter: 0.01
  orientation: [1.0, 0.0, 0.0, 0.0]     # the gripper pointing down
  keyframes:
    - {at: 0.0, relative_to: start}
    - {at: 0.2, relative_to: can, offset: [0.0, 0.0, 0.12]}
    - {at: 0.28, relative_to: can, offset: [0.0, 0.0, 0.03]}
    - {at: 0.36, relative_to: can, offset: [0.0, 0.0, 0.03], grasp: true}
    - {at: 0.45, relative_to: can, offset: [0.0, 0.0, 0.19]}
    - {at: 0.72, relative_to: bin, offset: [0.0, 0.0, 0.19]}
    - {at: 0.8, relative_to: bin, offset: [0.0, 0.0, 0.07]}
    - {at: 0.88, relative_to: bin, offset: [0.0, 0.0, 0.07], grasp: false}
    - {at: 1.0, relative_to: bin, offset: [0.0, 0.0, 0.19]}
