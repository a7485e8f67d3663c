# Collision model of the UR5e for the collision-distance rows (CollisionDistance): one capsule
# per link, in the link's frame (the URDF's links; points in m), and the world obstacles of the
# pick-and-place task in base_link.
#
# Each capsule is the smallest one along one of the link's axes that contains the link's
# collision mesh of ur_description (meshes/ur5e/collision/*.stl placed by the <collision>
# origins of urdf/ur_macro.xacro, with shoulder_offset 0.138 and elbow_offset 0.007 of
# config/ur5e/physical_parameters.yaml), its ends and radius rounded outwards to the
# millimetre: every vertex of the mesh lies inside it (the fit: scripts/fit_collision_capsules.py
# MESH_DIR; the tests check the arm capsules span their links as the kinematics place them).
links:
  base_link_inertia:      # mesh: cylinder r 0.0755, z 0 .. 0.099
    capsule: {a: [0.0, -0.003, 0.038], b: [0.0, 0.001, 0.038], radius: 0.085}
  shoulder_link:          # mesh: x +-0.060, y -0.074 .. 0.060, z -0.064 .. 0.072
    capsule: {a: [0.0, -0.016, -0.003], b: [0.0, 0.0, -0.003], radius: 0.085}
  upper_arm_link:         # mesh: x -0.485 .. 0.061, y +-0.060, z 0.060 .. 0.210
    capsule: {a: [-0.428, 0.0, 0.129], b: [-0.011, 0.0, 0.129], radius: 0.090}
  forearm_link:           # mesh: x -0.431 .. 0.058, y +-0.058, z -0.050 .. 0.060
    capsule: {a: [-0.390, 0.0, 0.017], b: [0.004, 0.0, 0.017], radius: 0.073}
  wrist_1_link:           # mesh: x +-0.039, y -0.054 .. 0.056, z -0.074 .. 0.039
    capsule: {a: [0.0, -0.001, -0.023], b: [0.0, -0.001, 0.002], radius: 0.065}
  wrist_2_link:           # mesh: x +-0.039, y -0.057 .. 0.053, z -0.046 .. 0.039
    capsule: {a: [0.0, -0.029, -0.012], b: [0.0, 0.039, -0.012], radius: 0.051}
  wrist_3_link:           # mesh: x +-0.038, y -0.044 .. 0.038, z -0.046 .. 0.000 (tool0 at z 0)
    capsule: {a: [0.0, -0.005, -0.027], b: [0.0, 0.005, -0.027], radius: 0.042}

# World obstacles, in base_link (m). The robot stands on a pedestal on a table 0.55 m below
# its base link; the box of Section 4 stands on the table below the pick pose, its top 5 cm
# below tool0 at the pick (the vacuum gripper's length: the gripper touches the box by design
# and is not a collision body).
obstacles:
  table:                  # the half-space z <= -0.55
    plane: {normal: [0.0, 0.0, 1.0], offset: -0.55}
  pedestal:               # under the base: x, y +-0.09, z -0.55 .. 0
    box: {center: [0.0, 0.0, -0.275], size: [0.18, 0.18, 0.55]}
  box:                    # the box picked at (0.25, -0.5, -0.35): top at z -0.40
    box: {center: [0.25, -0.5, -0.475], size: [0.3, 0.2, 0.15]}

# The pairs that can meet (adjacent links excluded: their joint keeps them together).
pairs:
  - [forearm_link, base_link_inertia]
  - [wrist_1_link, base_link_inertia]
  - [wrist_2_link, base_link_inertia]
  - [wrist_3_link, base_link_inertia]
  - [wrist_1_link, shoulder_link]
  - [wrist_2_link, shoulder_link]
  - [wrist_3_link, shoulder_link]
  - [wrist_2_link, upper_arm_link]
  - [wrist_3_link, upper_arm_link]
  - [forearm_link, box]
  - [wrist_1_link, box]
  - [wrist_2_link, box]
  - [wrist_3_link, box]
  - [upper_arm_link, table]
  - [forearm_link, table]
  - [wrist_1_link, table]
  - [wrist_2_link, table]
  - [wrist_3_link, table]
  - [forearm_link, pedestal]
  - [wrist_1_link, pedestal]
  - [wrist_2_link, pedestal]
  - [wrist_3_link, pedestal]
