# joint_limits_qp on a UR5e: a ROS 2 parameter file (ros2 run ... --ros-args --params-file),
# read unchanged by the simulator (joint_limits_qp/config.py validates every key; see
# docs/ur5e.md for the table). Doubles carry a decimal point: ROS refuses 500 for a double.
# Per-joint lists follow joint_names: shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2,
# wrist_3 (the order of /forward_position_controller/commands).

controller:
  ros__parameters:
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
                  wrist_2_joint, wrist_3_joint]
    urdf: ''                      # empty: urdf/ur5e.urdf (the node: robot_description)
    tf_prefix: ''                 # the UR driver's tf_prefix, added to the names below
    base_frame: base_link         # goals, J and the tool pose are in this frame
    tool_frame: tool0
    rate: 500.0                   # Hz, the UR e-series control rate; dt = 2 ms
    # The bounds below scale with it (docs/faults.md, "Values that break the control step"):
    # at most 4.2e7 Hz (the rounding of q, amplified by 2/dt^2 in (26)/(36), would exceed the
    # acceleration limits), and the configured method's precondition must hold: viability
    # (and invariance with p = 1) need dt |ddq_min| <= |dq_min|, dt ddq_max <= dq_max and
    # q_max - q_min >= dt^2 |ddq_min| (1 + |ddq_min| / ddq_max) / 2 (and its mirror) per
    # joint, i.e. rate >= 3.18 Hz with the limits below.

    # Bound method (Section 2) and every method's parameters, so that `method` can be
    # switched at run time. Default: PSAP-aided invariance with p = 2, the paper's choice.
    method: invariance
    invariance.p: 2.0
    psap.p: 100.0                 # Section 3's choice
    cbf.alpha: 15.0               # Section 3's choice (alpha_1 = alpha_2 = alpha_3)
    cbf.alpha1: 0.0               # each alone (0: cbf.alpha)
    cbf.alpha2: 0.0
    cbf.alpha3: 0.0

    # The robot's own position, velocity and effort limits come from its URDF (the
    # robot_description topic on the robot, urdf/ur5e.urdf in the simulator: +-2 pi, elbow
    # +-pi; pi rad/s): robot_limits.q_min/q_max and limits.dq_max may override them (within
    # the URDF's), this file adds only what the task needs.

    # Enforced position limits: conservative task limits for the pick-and-place of Section 4
    # (like the paper, "carefully adjusted" to keep the arm clear of the base and the table):
    # - shoulder_pan in [-pi, pi]: one turn is enough for the task;
    # - shoulder_lift <= 0.15 rad: the upper arm may tilt at most 8.6 deg below horizontal;
    #   on the straight line from the picking pose to the intermediate one it would reach
    #   0.37 rad (measured with the limits ignored, docs/ur5e.md);
    # - elbow in [0.3, 2.0]: the elbow-up branch, away from the stretched singularity (0), and
    #   never folded beyond 2.0 rad, which the lines home -> pick and pick -> intermediate
    #   would exceed (2.42 rad) by bringing the wrist close to the base;
    # - wrist_1 in [-5.0, 0.0]; wrist_2 in [-2.8, -0.35], away from the wrist singularities at
    #   0 and -pi; wrist_3 keeps the robot's +-2 pi.
    limits.q_min: [-3.141592653589793, -3.141592653589793, 0.3, -5.0, -2.8,
                   -6.283185307179586]
    limits.q_max: [3.141592653589793, 0.15, 2.0, 0.0, -0.35, 6.283185307179586]
    # Acceleration: UR publishes none (has_acceleration_limits: false). Chosen so that the
    # torque they need stays within the effort limits with margin for a payload: with every
    # joint at its acceleration limit at once (all 64 sign combinations), at rest, over 1500
    # random configurations and the stretched arm, the bare arm needs at most 24, 94, 35, 3.5,
    # 1.1, 0.02 N m (gravity included) against 150, 150, 150, 28, 28, 28 N m
    # (pinocchio RNEA on urdf/ur5e.urdf; test/test_config.py re-checks it). 5 rad/s^2 also
    # reaches full speed in 0.63 s, ample for a task at 0.25 m/s.
    limits.ddq_max: [5.0, 5.0, 5.0, 10.0, 10.0, 10.0]
    # Jerk, used by method viability_jerk only (the others ignore it). UR publishes none, for
    # its own trajectory generation either. 40 ddq_max per joint: the acceleration ramps from 0
    # to its limit in 25 ms (12.5 control periods, as long as servoj's default 0.03 s
    # lookahead would smooth it anyway), at most 8 % of the limit per period; the task itself
    # needs 3 rad/s^3 (p99 with invariance) and only its goal switches ask for more.
    limits.dddq_max: [200.0, 200.0, 200.0, 400.0, 400.0, 400.0]

    # Eq. (32): K = 10 I, D = 2 sqrt(K) (linear x y z, then angular). The discrete loop is
    # stable for K dt^2 < 1 and K dt / 2 < D < 2 / dt: K < 2.5e5, D < 1000 at 500 Hz.
    gains.stiffness: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
    gains.damping: [6.324555320336759, 6.324555320336759, 6.324555320336759,
                    6.324555320336759, 6.324555320336759, 6.324555320336759]

    # Regularisation of eq. (31) (joint_limits_qp/motion/cartesian.py, docs/ur5e.md for its cost):
    # lambda^2 ||ddq||^2 plus w ||ddq + D_p dq||^2, both at their *_min floors while the
    # manipulability sqrt(det(J J^T)) is above the threshold (0.046 or more along the task),
    # rising to the maxima at a singularity (stretched arm, wrist_2 = 0).
    regularisation.damping: 1.0e-4
    regularisation.damping_min: 1.0e-6
    regularisation.posture_weight: 3.0e-4
    regularisation.posture_weight_min: 1.0e-5
    regularisation.posture_damping: 10.0        # 1/s, at most 1/dt (500 at 500 Hz)
    regularisation.manipulability_threshold: 0.03
    # Relative weights, at most 1.4e3 (the QP's absolute tolerance 1e-11 against the rounding
    # of H); damping + posture_weight must stay below the smallest of them.
    regularisation.task_weights: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]

    # Goal splines: peak tool speed and angular speed, shortest duration (dt <= duration <=
    # dt / eps = 9e12 s at 500 Hz: the time must resolve a step until the spline ends, so the
    # speeds must exceed 4.3e-13 m/s and 6.5e-13 rad/s).
    trajectory.linear_speed: 0.25
    trajectory.angular_speed: 0.5
    trajectory.min_duration: 1.0
    # Twist streams on ~/twist_cmd (docs/teleop.md): commands faster than these are refused;
    # the reference ramps to the command within the accelerations; a command older than the
    # timeout (by its stamp, or since it came) ramps the reference to rest.
    twist.max_linear_speed: 0.5
    twist.max_angular_speed: 1.0
    twist.max_linear_acceleration: 1.0
    twist.max_angular_acceleration: 2.0
    twist.timeout: 0.1
    # A goal counts as reached once its spline has ended and the tool is this close.
    goal.position_tolerance: 0.001
    goal.orientation_tolerance: 0.01

    # The bounds use the integrated command (q_cmd, dq_cmd), as in the paper's experiment;
    # when a measured position differs from q_cmd by more than this, the command is
    # re-synchronised to the measurement.
    state.resync_threshold: 0.05
    # No valid joint state for this long: the arm is brought to rest and the goal dropped.
    state.timeout: 0.1

    # How the commands reach the driver (read-only; docs/ros.md, "Commands that survive a late
    # tick"). position: each step one position on /forward_position_controller/commands, which
    # the driver holds when the next one is late (a velocity step to zero in 2 ms); trajectory:
    # each step a trajectory_msgs/JointTrajectory for joint_trajectory_controller (or the UR
    # driver's scaled_joint_trajectory_controller) holding the committed motion and its braking
    # continuation to rest, which the driver plays on when the next one is late.
    command_interface: position
    # trajectory: how late (s) a plan may reach the driver after its publication and change
    # nothing already played; every command is this much later than with position.
    command.latency_margin: 0.004

    # Payload on tool0 (as on the UR's installation screen): mass (kg), centre of mass in
    # tool0 (m) and the inertia about it (Ixx Iyy Izz Ixy Ixz Iyz, kg m^2; zeros: a point
    # mass). With a payload (or torque limits on) the configuration checks that every joint
    # can deliver limits.ddq_max with it (at rest, every joint at an acceleration limit at
    # once, every sign, 300 configurations): the limits above carry up to ~3 kg at 5 cm.
    payload.mass: 0.0
    payload.center_of_mass: [0.0, 0.0, 0.0]
    payload.inertia: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Joint torque limits tau_min <= M ddq + h <= tau_max as rows of the QP (the URDF's effort
    # limits times the scale); the joint bounds win where both cannot hold (reported).
    torque_limits.enabled: false
    torque_limits.scale: 1.0
    # Collision distances d >= min_distance between the links' capsules and the obstacles of
    # the collision model (urdf/ur5e_collision.yaml: the table, the pedestal, the box of the
    # pick-and-place) as QP rows, the viability construction along d with the braking
    # (m/s^2); pairs farther than detection_distance cost nothing. A pair entering it is
    # viable up to sqrt(2 braking (detection_distance - min_distance - margin)) m/s.
    collision.enabled: false
    collision.model: ''
    collision.obstacles: [table, pedestal, box]
    collision.min_distance: 0.02
    collision.detection_distance: 0.25
    collision.braking: 1.0
    collision.method: viability
    collision.margin: 0.0

fake_hardware:
  ros__parameters:
    joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
                  wrist_2_joint, wrist_3_joint]
    # Home: tool0 pointing down at (0.4919, 0.1333, 0.4879) in base_link.
    initial_positions: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966,
                        -1.5707963267948966, 0.0]
    rate: 500.0                   # the controller's rate (the simulator runs both at one)
    noise_std: 0.0                # rad, Gaussian, on the published positions; below 2 pi
    latency_steps: 0
    seed: 0

pick_and_place:
  ros__parameters:
    frame_id: base_link
    # Section 4: home -> pick (a box 0.35 m below the base link, beside the robot) ->
    # intermediate -> place (a storage cell on the other side) -> home. The robot starts at
    # home (fake_hardware.initial_positions). Orientations are quaternions x y z w; tool0
    # points down in all of them.
    waypoints: [pick, intermediate, place, home]
    pick.position: [0.25, -0.5, -0.35]
    pick.orientation: [0.7071067811865476, -0.7071067811865476, 0.0, 0.0]
    intermediate.position: [0.2, 0.5, -0.3]
    intermediate.orientation: [-0.2815395311427007, 0.9595496299847904, 0.0, 0.0]
    place.position: [0.1, 0.6, 0.15]
    place.orientation: [0.0, 1.0, 0.0, 0.0]
    home.position: [0.4919, 0.1333, 0.4879]
    home.orientation: [0.7071067811865476, -0.7071067811865476, 0.0, 0.0]
    goal_timeout: 30.0            # s, longest wait for one goal
    settle_time: 0.2              # s a goal must stay reached before the next is sent
