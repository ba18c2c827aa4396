# Reaching a rotated target frame (2-D, pbdlib reach_target data; see docs/benchmarks.md).
name: reach_target
robot: point            # a free effector: no kinematics, no joint space
dim: 2
objects: [start, target]
relations:
  - {object: start, reference: initial, frame: object}     # offset in the start frame
  - {object: target, reference: initial, frame: object}    # offset in the target's local frame (approach along its 2nd axis)
alignment: {method: none}   # time-warping the training demos did not help here (docs/benchmarks.md)
kernel:
  bandwidth: 0.05
  regression: ll            # local-linear: no bias on the steep mid-motion slope and at the ends
  covariance: joint         # the two relations' errors are correlated: fuse by generalised least squares
  shrinkage: 0.0
  variance_floor: {position: 1.0e-4}   # data in GUI units (about ±100)
reproduction: {method: fusion, steps: 100}
