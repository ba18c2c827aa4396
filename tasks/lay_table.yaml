# Lay a table: saucer, cup and plate, each picked up and laid at its place (thesis §7.2: "the order of the pieces
# is arbitrary, except that the saucer is always laid before the cup"). Not one skill but three sub-actions, each
# learned as its own skill from the segments of the demonstrations, and the order between them learned as a partial
# order (docs/tasks.md, "Sub-actions in any order"). The cup is laid on the saucer, so success also says the saucer
# came first. The pieces are small enough for Zora's gripper (at most 5 cm across).
name: lay_table
robot: zora
objects:
  - name: saucer               # a flat disc, 5 cm across, 2.4 cm tall (its frame is its centre)
    moving: true
    shape: cylinder
    size: [0.05, 0.05, 0.024]
    mass: 0.08
    colour: [0.85, 0.85, 0.95]
    graspable: true
    at: {position: [0.46, -0.28], stands_on: table, range: {x: [0.43, 0.49], y: [-0.31, -0.25]}}
  - name: cup                  # 4 cm across, 6 cm tall
    moving: true
    shape: cylinder
    size: [0.04, 0.04, 0.06]
    mass: 0.06
    colour: [0.9, 0.3, 0.2]
    graspable: true
    at: {position: [0.57, -0.16], stands_on: table, range: {x: [0.54, 0.60], y: [-0.19, -0.13]}}
  - name: plate                # 5 x 5 cm, 2.4 cm tall
    moving: true
    shape: box
    size: [0.05, 0.05, 0.024]
    mass: 0.08
    colour: [0.95, 0.8, 0.3]
    graspable: true
    at: {position: [0.45, -0.07], stands_on: table, range: {x: [0.42, 0.48], y: [-0.10, -0.04]}}
  - name: saucer_spot          # where the saucer (and on it the cup) is laid; a mark on the table top
    shape: box
    size: [0.07, 0.07, 0.002]
    fixed: true
    collides: false
    colour: [0.2, 0.5, 0.9]
    body_at: [0.0, 0.0, 0.5]
    at: {position: [0.45, 0.14], stands_on: table}
  - name: plate_spot           # where the plate is laid
    shape: box
    size: [0.07, 0.07, 0.002]
    fixed: true
    collides: false
    colour: [0.2, 0.8, 0.4]
    body_at: [0.0, 0.0, 0.5]
    at: {position: [0.57, 0.24], stands_on: table}
relations:
  # each piece where it stood at the start of its sub-action (the grasp), and its place (the release)
  - {object: saucer, reference: initial, frame: world, dims: pose}
  - {object: cup, reference: initial, frame: world, dims: pose}
  - {object: plate, reference: initial, frame: world, dims: pose}
  - {object: saucer_spot, reference: initial, frame: world, dims: position}
  - {object: plate_spot, reference: initial, frame: world, dims: position}
subactions:                    # each learned as its own skill from its segment of every demonstration
  - {name: saucer, grasps: saucer, relations: [saucer, saucer_spot]}
  - {name: cup, grasps: cup, relations: [cup, saucer_spot]}
  - {name: plate, grasps: plate, relations: [plate, plate_spot]}
alignment: {method: dtw, signals: [effector], band: 0.2}
kernel:
  bandwidth: 0.02
  variance_floor: {position: 1.0e-6, angle: 0.0685}
reproduction:
  method: batch
  steps: 80                    # per sub-action
  # the other pieces are obstacles of each sub-action's plan (docs/tasks.md): a 4 cm margin pushed the hand off its
  # grasp beside a laid piece 6 cm away (docs/benchmarks.md, "Sub-actions in any order")
  obstacles: {margin: 0.02, sigma: 0.005, alpha: 100.0}
  factors: [upright_carry]
layout:
  table: {center: [0.65, 0.0], size: [0.56, 1.2, 0.75]}
  camera: {eye: [1.2, -0.85, 1.5], target: [0.45, 0.0, 0.9], fov: 50}
tool:
  # after a release the plan itself lifts the gripper straight up as the demonstrations did; the executor's own
  # back-off would skip on to where the rest of the plan keeps clear of the laid piece, and the cup comes back to
  # the saucer (docs/tasks.md, "Sub-actions in any order")
  retreat: 0.0
start:
  effector: [0.42, 0.0, 1.2]
  ik_seed: {zora: [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]}
success:
  metric: place_error_m
  all:
    - {no_contact: obstacles}
    - {grasped: saucer}
    - {grasped: cup}
    - {grasped: plate}
    - {within: {object: saucer, of: saucer_spot, distance: 0.02, axes: xy, metric: saucer_error_m}}
    - {within: {object: cup, of: saucer_spot, distance: 0.02, axes: xy, metric: cup_error_m}}
    - {within: {object: plate, of: plate_spot, distance: 0.02, axes: xy, metric: place_error_m}}
    - {rests_on: {object: saucer, surface: table, tolerance: 0.01, metric: saucer_rest_m}}
    - {rests_on: {object: cup, surface: saucer, tolerance: 0.01, metric: cup_rest_m}}   # so the saucer came first
    - {rests_on: {object: plate, surface: table, tolerance: 0.01, metric: plate_rest_m}}
    - {upright: {object: cup, max_deg: 10, when: end}}
demonstrator:
  demos: 8
  duration: [6.0, 8.0]         # s per sub-action
  time_warp: 0.3
  jitter: 0.01
  orientation: [1.0, 0.0, 0.0, 0.0]     # the gripper pointing down
  before: [[saucer, cup]]      # kept in every demonstration; the other pairs in a random order per demonstration
  subactions:                  # the tool's keyframes of each sub-action, at progress within it
    saucer:
      - {at: 0.0, relative_to: saucer, offset: [0.0, 0.0, 0.12]}
      - {at: 0.16, relative_to: saucer, offset: [0.0, 0.0, 0.004]}
      - {at: 0.28, relative_to: saucer, offset: [0.0, 0.0, 0.004], grasp: true}
      - {at: 0.4, relative_to: saucer, offset: [0.0, 0.0, 0.15]}
      - {at: 0.7, relative_to: saucer_spot, offset: [0.0, 0.0, 0.15]}
      - {at: 0.82, relative_to: saucer_spot, offset: [0.0, 0.0, 0.019]}
      - {at: 0.9, relative_to: saucer_spot, offset: [0.0, 0.0, 0.019], grasp: false}
      - {at: 1.0, relative_to: saucer_spot, offset: [0.0, 0.0, 0.14]}
    cup:
      - {at: 0.0, relative_to: cup, offset: [0.0, 0.0, 0.12]}
      - {at: 0.16, relative_to: cup, offset: [0.0, 0.0, 0.015]}
      - {at: 0.28, relative_to: cup, offset: [0.0, 0.0, 0.015], grasp: true}
      - {at: 0.4, relative_to: cup, offset: [0.0, 0.0, 0.17]}
      - {at: 0.7, relative_to: saucer_spot, offset: [0.0, 0.0, 0.17]}
      - {at: 0.82, relative_to: saucer_spot, offset: [0.0, 0.0, 0.073]}
      - {at: 0.9, relative_to: saucer_spot, offset: [0.0, 0.0, 0.073], grasp: false}
      - {at: 1.0, relative_to: saucer_spot, offset: [0.0, 0.0, 0.17]}
    plate:
      - {at: 0.0, relative_to: plate, offset: [0.0, 0.0, 0.12]}
      - {at: 0.16, relative_to: plate, offset: [0.0, 0.0, 0.004]}
      - {at: 0.28, relative_to: plate, offset: [0.0, 0.0, 0.004], grasp: true}
      - {at: 0.4, relative_to: plate, offset: [0.0, 0.0, 0.15]}
      - {at: 0.7, relative_to: plate_spot, offset: [0.0, 0.0, 0.15]}
      - {at: 0.82, relative_to: plate_spot, offset: [0.0, 0.0, 0.019]}
      - {at: 0.9, relative_to: plate_spot, offset: [0.0, 0.0, 0.019], grasp: false}
      - {at: 1.0, relative_to: plate_spot, offset: [0.0, 0.0, 0.14]}
