# Annotated example: pick a mug and place it at a target (thesis §5.2.1, fig 5.3).
name: pick_and_place
robot: zora                  # zora | hal | panda | iiwa | xarm6 | point | path/to/robot.urdf
objects:
  - {name: mug, moving: true}    # carried during the task
  - target                       # a constant frame
relations:
  # the hand relative to where the mug stood at the start, in the mug's frame (grasp the handle
  # whatever the mug's rotation), with the relative orientation
  - {object: mug, reference: initial, frame: object, dims: pose}
  # the hand relative to the target, in world coordinates
  - {object: target, reference: live, frame: world, dims: position}
joint_constraints: on        # learn absolute joint angles too (thesis §5.2.2)
alignment:
  method: ddtw               # dtw | ddtw | none (thesis §4.2)
  signals: [effector, mug]   # what is compared when aligning
  band: 0.2                  # Sakoe-Chiba band as a fraction of the length, or null
kernel:
  bandwidth: 0.05            # Gaussian kernel width in normalised time [0, 1]
  variance_floor:            # smallest variances (squared SI units)
    position: 1.0e-6         # (1 mm)^2
    angle: 7.6e-5            # (0.5 deg)^2
reproduction:
  method: batch              # batch | incremental | greedy | astar | fusion
  steps: 100                 # time steps of the learned skill
  obstacles: {margin: 0.02, sigma: 0.01, alpha: 100.0}
