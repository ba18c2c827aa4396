# Zora (thesis §3.3.2, appendix B; dbnimit/robots/modelgen.py) as the three thesis tasks use it.
format_version: 1
name: zora
description: Zora's six PowerCube arm on the B21R-like base box, parallel gripper (the thesis robot)
urdf: {data: zora.urdf}
flange: gripper_tcp          # the tool frame is in the URDF already (z approach, fingers closing along x)
gripper: {finger_left_joint: [0.0, 0.034], finger_right_joint: [0.0, 0.034]}   # open, closed (m)
acceleration: 10.471975511965976   # PowerCube PR 070: 600 deg/s² (table B.1)
home_seed: [0.0, 0.6, 0.0, 1.2, 0.0, 0.0]   # shoulder and elbow bent: forearm forward and down
spheres: zora_spheres.csv   # python -m dbnimit.robots.meshfit zora writes it
sphere_fit: {gap: 0.012, max_spheres: 220}   # m; the budget (docs/robots.md, "Mesh-fitted spheres")
