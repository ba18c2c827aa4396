# Pick an object and place it at a target (thesis §6.1, figs 6.1-6.7).
# Object names are the demonstrator's (dbnimit.demonstrator): `object` is the moved box, `target`
# the place marker on the table. Reproduced on Zora, whose body differs from the human
# demonstrator's: joint constraints are off (thesis §6.1.2); the relations carry the task.
name: pick_and_place
robot: zora                  # zora | hal | panda | iiwa | xarm6 | point | path/to/robot.urdf
objects:
  - {name: object, moving: true}   # carried during the task
  - target                         # a constant frame (the place marker)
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
reproduction:
  method: batch              # batch | incremental | greedy | astar | fusion
  steps: 100                 # time steps of the learned skill
  obstacles: {margin: 0.04, sigma: 0.005, alpha: 100.0}   # clearance: Zora's spheres under-cover its boxes by mm
  # while the learned grasp holds, the tool turns about the vertical only: the box is put down as upright as it
  # was picked up (without, U-shape plans tilted it 15-17 deg and it fell 2 cm off target; docs/benchmarks.md)
  factors: [upright_carry]
