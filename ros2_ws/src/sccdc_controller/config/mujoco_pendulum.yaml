# A hinged link driven by a torque motor, order 2, simulated by MuJoCo (config/models/pendulum.xml).
#   x1 = link angle [rad] (0: hanging down), x2 = its rate [rad/s], u = motor torque [N m]
# The controller believes the nominal model below (a designer's estimate of the link:
#   x1' = x2,   x2' = u / I - (MgL / I) sin x1 + Delta2);
# the truth is the MJCF: inertia from the geometry (0.1227 kg m^2 with the armature, not 0.11),
# gravity torque 2.943 sin x1 (not 2.8), joint damping 0.02 N m s: the ESO absorbs the difference.
# The stack talks ROS's standard interfaces: the plant publishes sensor_msgs/JointState on
# joint_states and takes std_msgs/Float64MultiArray efforts on effort_controller/commands, as a
# ros2_control robot (joint_state_broadcaster, a forward effort controller) does.
/**:
  ros__parameters:
    dt_s: 1.0e-3
    duration_s: 10.0
    plant:
      order: 2
      engine: mujoco
      mjcf: models/pendulum.xml
      constants:
        I: 0.11     # nominal inertia about the hinge [kg m^2]
        MgL: 2.8    # nominal gravity torque amplitude [N m]
        A: 2.0      # amplitude of the injected disturbance [rad/s^2]
        w: 2.0      # its frequency [rad/s]
      mu: ["1", "1/I"]
      G: ["0", "-(MgL/I)*sin(x1)"]
      delta: ["0", "A*sin(w*t)"]
      x0: [0.0, 0.0]
      k_c: [1.0, 3.0]
      units: ["rad", "rad/s"]
      u_max: 5.0    # the motor's ctrlrange in the MJCF (checked to agree)
    reference:
      x1d: "0.5*sin(t)"
      fade_s: 1.0
    interface:
      state: joint_state
      command: float64_multi_array
      joints: ["hinge", "hinge"]
      fields: ["position", "velocity"]
    eso:
      kind: [none, eso2]
      omega: [0.0, 60.0]
    controller:
      law: sccdc
    sccdc:
      k: [6.0, 6.0]
      b: [1.0e-6, 1.0e-6]
      L: [0.5, 2.5]
    fnrcdc:
      k: [6.0, 6.0]
    flc:
      k: [6.0, 6.0]
    rfc:
      k: [6.0, 6.0]
    # mismatch the sweep draws: every mass and inertia of the MJCF by 0.8..1.2, the disturbance
    sweep:
      mass_scale: [0.8, 1.2]
      constants:
        A: [1.0, 2.0]
        w: [1.5, 2.5]
      x0_lo: [-0.05, -0.1]
      x0_hi: [0.05, 0.1]
