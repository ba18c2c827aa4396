# UFactory xArm 6 with its gripper as the three thesis tasks use it (docs/robots.md, "Robot profiles").
format_version: 1
name: xarm6
description: UFactory xArm 6 with the xArm gripper, on a pedestal in front of the task table
urdf: {pybullet_data: xarm/xarm6_with_gripper.urdf}
flange: xarm_gripper_base_link
# tool frame: z the approach axis, x the fingers' closing direction (the gripper's y), 2 cm short of the
# open fingertips (0.162 m beyond the gripper base)
tool: {xyz: [0.0, 0.0, 0.142], rpy: [0.0, 0.0, 1.5707963267948966]}
# at x = -0.05 pouring succeeded 19 of 20 (mouth 2.9 cm from the glass's axis, median; 5.7 cm at worst), at 0.0 20 of 20
# (1.6 cm, 3.4 cm at worst): bench robots' contexts
mount: {xyz: [0.0, 0.0, 0.7], rpy: [0.0, 0.0, 0.0], pedestal: [0.2, 0.2]}
# the six joints of the gripper's linkage move together (the URDF's <mimic> multiplier 1); 0 is open
gripper: {drive_joint: [0.0, 0.85], left_finger_joint: [0.0, 0.85], left_inner_knuckle_joint: [0.0, 0.85],
          right_outer_knuckle_joint: [0.0, 0.85], right_finger_joint: [0.0, 0.85], right_inner_knuckle_joint: [0.0, 0.85]}
acceleration: 10.0       # no datasheet table: dbnimit's default (rad/s²)
home_seed:
  default: [0.0, -0.5, -1.0, 0.0, 1.5, 0.0]
  # the side grasp on the wrist branch with joint 5 well inside its range (-1.69 ... 3.14 rad; the IK's other
  # branch sits at -1.58, where the plan's pour pinned it to the limit) and joint 6 free to turn both ways
  pouring: [-1.15, -0.52, -0.12, 1.91, 1.32, 0.59]
spheres: xarm6_spheres.csv   # python -m dbnimit.robots.meshfit xarm6 writes it
sphere_fit: {gap: 0.010, max_spheres: 500, gap_step: 0.001}   # m; the budget (docs/robots.md, "Mesh-fitted spheres")
contacts: [left_finger, right_finger]   # the finger pads hold the object; the knuckles only carry them
