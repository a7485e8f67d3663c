# ros2_control on mock hardware for the UR5e, configured as the Universal Robots driver
# configures its controller manager (ur_robot_driver config/ur_controllers.yaml): 500 Hz, the
# joint_state_broadcaster and the streaming forward_position_controller on the six joints;
# joint_trajectory_controller for the trajectory interface.
# Used by launch/ur5e_mock.launch.py (ros2_control_node --params-file).

controller_manager:
  ros__parameters:
    update_rate: 500              # Hz, the e-series control rate
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    forward_position_controller:
      type: position_controllers/JointGroupPositionController
    joint_trajectory_controller:
      type: joint_trajectory_controller/JointTrajectoryController

forward_position_controller:
  ros__parameters:
    joints:
      - shoulder_pan_joint
      - shoulder_lift_joint
      - elbow_joint
      - wrist_1_joint
      - wrist_2_joint
      - wrist_3_joint

# The trajectory interface (command_interface:=trajectory): the streamed plans, as the UR
# driver's scaled_joint_trajectory_controller takes them (without the speed scaling). The mock
# hardware of ur_description takes one command interface a joint (position); each plan ends at
# rest, so a last point with a nonzero velocity stays refused (the default).
joint_trajectory_controller:
  ros__parameters:
    joints:
      - shoulder_pan_joint
      - shoulder_lift_joint
      - elbow_joint
      - wrist_1_joint
      - wrist_2_joint
      - wrist_3_joint
    command_interfaces:
      - position
    state_interfaces:
      - position
      - velocity
    # A new plan starts from the last command, not the measurement (the plans cover the present,
    # so it is never used as a start; with the measurement a late plan would blend from it).
    open_loop_control: true
    interpolation_method: splines
