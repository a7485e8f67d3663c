# Initial joint positions of the mock hardware (ur_description's initial_positions_file
# format): home, as fake_hardware.initial_positions in ur5e.yaml. ur_description's own
# default (elbow 0, wrist_2 0) lies outside the task's position limits.
shoulder_pan_joint: 0.0
shoulder_lift_joint: -1.5707963267948966
elbow_joint: 1.5707963267948966
wrist_1_joint: -1.5707963267948966
wrist_2_joint: -1.5707963267948966
wrist_3_joint: 0.0
