# Wipe a whiteboard in a zig-zag, starting at the upper-left corner (thesis §6.3, figs 6.14-6.17).
# Board size enters through its four corners, as in the thesis (§5.2.1: "four constraints;
# corners vs. end-effector"): one relation per corner, each in the board's own frame (x to the
# right, y downwards, z into the board). Where the demonstrations' boards differed in size, a
# corner's offset varies with the distance from that corner, so its variance grows there; the
# product of the four Gaussians then leans on the nearest corners and the zig-zag stretches
# with a new board (docs/tutorial.md, "Whiteboard: how size generalises").
# The corners are frames of the `board` body (its frame is the upper-left corner of the area, x to the right,
# y downwards, z into the board); the demonstrator's demonstrations carry the board, the corners are added
# from its size (dbnimit.execution.retarget).
name: whiteboard
robot: zora
objects:
  - name: board
    learn: false               # simulated; the relations use its corners
    shape: box
    size: [0.28, 0.20, 0.01]
    size_range: {x: [0.24, 0.31], y: [0.18, 0.25]}
    fixed: true
    collides: false            # the sponge is compliant: wiping is measured geometrically, the board does not push back
    colour: [0.95, 0.95, 0.95]
    body_at: [0.5, 0.5, 0.6]   # the panel behind the area's plane
    # vertical, facing Zora, 0.62 m in front of its base; the position is the area's centre
    at: {position: [0.62, 0.0, 1.05], anchor: [0.5, 0.5, 0.0], orientation: [0.5, -0.5, 0.5, -0.5],
         range: {y: [-0.06, 0.06], z: [1.0, 1.1]}}
  - {name: corner_ul, frame_of: {object: board, point: [0, 0, 0]}}
  - {name: corner_ur, frame_of: {object: board, point: [1, 0, 0]}}
  - {name: corner_lr, frame_of: {object: board, point: [1, 1, 0]}}
  - {name: corner_ll, frame_of: {object: board, point: [0, 1, 0]}}
relations:
  - {object: corner_ul, reference: initial, frame: object, dims: position}
  - {object: corner_ur, reference: initial, frame: object, dims: position}
  - {object: corner_lr, reference: initial, frame: object, dims: position}
  - {object: corner_ll, reference: initial, frame: object, dims: position}
joint_constraints: off
alignment:
  method: ddtw               # derivatives: strokes pair up whatever the board's position (no
                             # alignment: coverage 0.56-0.68 with 4 time-warped demonstrations)
  signals: [effector]
  band: 0.2
kernel:
  bandwidth: 0.01            # strokes are short in normalised time
  variance_floor:
    position: 1.0e-6

# ---- the simulator (docs/tasks.md)
layout:
  table: {center: [0.65, 0.0], size: [0.56, 1.2, 0.75]}
  camera: {eye: [-0.05, -0.8, 1.35], target: [0.6, 0.0, 1.05], fov: 50}
start:
  effector: [0.47, 0.0, 1.05]                # in front of the board
  ik_seed: [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]
tool:
  footprint: [0.10, 0.07]    # the demonstrator's sponge, its long side across the vertical strokes
success:                     # thesis §6.3: >= 90 % of the board wiped (and <= 5 % of a forbidden patch)
  metric: coverage
  all:
    - {no_contact: obstacles}
    - {no_contact: table}                 # the arm never presses on the table (it is in the planner's model too)
    - {covers: {surface: board, fraction: 0.9, contact: 0.02, cell: 0.005, forbidden_max: 0.05}}
variants:
  - name: patch              # fig 6.17: a forbidden rectangle, an obstacle in the robot's model only (§6.3.2)
    label: whiteboard + forbidden patch
    forbidden: {surface: board, region: [0.4, 0.35, 0.6, 0.65], thickness: 0.03, grow: 0.03}
demonstrator:
  script: whiteboard
  demos: 2
  camera: {eye: [-0.30, -0.85, 1.40], target: [0.32, -0.17, 1.08], fov: 55}
# ---- reproduction
reproduction:
  method: batch
  steps: 150
  obstacles: {margin: 0.01, sigma: 0.001, alpha: 100.0}   # sigma as tight as the 1 mm task floor: the patch wins
