# Reaching a rotated target frame (2-D, pbdlib reach_target data; see docs/benchmarks.md).
name: reach_target
robot: point            # a free effector: no kinematics, no joint space
dim: 2
objects: [start, target]
relations:
  - {object: effector, reference: initial}                 # offset from the effector's own start
  - {object: target, reference: initial, frame: object}    # offset in the target's local frame
alignment: {method: none}   # time-warping the training demos did not help here (docs/benchmarks.md)
kernel:
  bandwidth: 0.05
  variance_floor: {position: 1.0e-4}   # data in GUI units (about ±100)
reproduction: {method: fusion, steps: 100}
