# ros2_control on mock hardware for the UR5e, configured as the Universal Robots driver
# configures its controller manager (ur_robot_driver config/ur_controllers.yaml): 500 Hz, the
# joint_state_broadcaster and the streaming forward_position_controller on the six joints.
# Used by launch/ur5e_mock.launch.py (ros2_control_node --params-file).

controller_manager:
  ros__parameters:
    update_rate: 500              # Hz, the e-series control rate
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    forward_position_controller:
      type: position_controllers/JointGroupPositionController

forward_position_controller:
  ros__parameters:
    joints:
      - shoulder_pan_joint
      - shoulder_lift_joint
      - elbow_joint
      - wrist_1_joint
      - wrist_2_joint
      - wrist_3_joint
