# Franka Emika Panda as the three thesis tasks use it (docs/robots.md, "Robot profiles").
format_version: 1
name: panda
description: Franka Emika Panda with its parallel gripper, on a pedestal in front of the task table
urdf: {pybullet_data: franka_panda/panda.urdf}
flange: panda_hand
# tool frame: z the approach axis, x the fingers' closing direction (the hand's -y), 2 cm short of the
# fingertips (they end 0.112 m beyond the hand), as Zora's gripper_tcp sits 2 cm short of its fingertips.
# x = -y, not +y: with +y the top grasps of pick-and-place put joint 7 near its -2.9 rad limit and the plans
# flipped the wrist during the transport (9 sigma off the learned orientation on 20 of 20 contexts)
tool: {xyz: [0.0, 0.0, 0.092], rpy: [0.0, 0.0, -1.5707963267948966]}
mount: {xyz: [-0.1, 0.0, 0.7], rpy: [0.0, 0.0, 0.0], pedestal: [0.22, 0.22]}
gripper: {panda_finger_joint1: [0.04, 0.0], panda_finger_joint2: [0.04, 0.0]}   # open, closed (m)
acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]   # Franka datasheet (rad/s²)
home_seed:
  default: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]        # elbow up, hand pointing down
  pouring: [-0.92, 0.05, -0.01, -2.65, 2.17, 1.83, -2.0]  # hand level, pointing forward, elbow folded
# pouring's home (the side grasp beside the bottles) 10 cm farther from the base than Zora's, 10 cm more to the side
home: {pouring: [0.30, -0.30, 0.95]}
spheres: panda_spheres.csv   # python -m dbnimit.robots.meshfit panda writes it
sphere_fit: {gap: 0.011, max_spheres: 260}   # m; the budget (docs/robots.md, "Mesh-fitted spheres")
