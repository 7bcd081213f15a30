# A flexible-joint robot, order 4, simulated by MuJoCo (config/models/flexjoint.xml): a link and
# a motor rotor on one axis coupled by a fixed tendon of stiffness K.
#   x = (link angle [rad], link rate [rad/s], motor angle [rad], motor rate [rad/s]), u = motor torque [N m]
# The controller's nominal model is Spong's:
#   x1' = x2,  x2' = (K/I) x3 - (MgL/I) sin x1 - (K/I) x1 + Delta2,  x3' = x4,  x4' = u/J + (K/J)(x1 - x3) + Delta4
# with I = 0.05, J = 0.02, MgL = 0.5; the MJCF's link has I = 0.0468 and MgL = 0.540 from its
# geometry, the rotor J = 0.022 with its armature, and both joints are damped.
/**:
  ros__parameters:
    dt_s: 1.0e-3
    duration_s: 10.0
    plant:
      order: 4
      engine: mujoco
      mjcf: models/flexjoint.xml
      constants:
        I: 0.05     # nominal link inertia [kg m^2]
        J: 0.02     # nominal rotor inertia [kg m^2]
        K: 5.0      # joint stiffness [N m / rad] (the tendon's)
        MgL: 0.5    # nominal gravity torque amplitude [N m]
        d2: 0.5     # link-side injected disturbance [rad/s^2]
        d4: 2.0     # motor-side injected disturbance [rad/s^2]
      mu: ["1", "K/I", "1", "1/J"]
      G: ["0", "-(MgL/I)*sin(x1) - (K/I)*x1", "0", "(K/J)*(x1 - x3)"]
      delta: ["0", "d2*sin(2*t)", "0", "d4*sin(3*t)"]
      x0: [0.0, 0.0, 0.0, 0.0]
      k_c: [1.0, 2.0, 2.0, 4.0]
      units: ["rad", "rad/s", "rad", "rad/s"]
      u_max: 2.0    # the motor's ctrlrange in the MJCF
    reference:
      x1d: "0.5*sin(t)"
      fade_s: 1.0
    interface:
      state: joint_state
      command: float64_multi_array
      joints: ["link", "link", "motor", "motor"]
      fields: ["position", "velocity", "position", "velocity"]
    eso:
      kind: [none, eso2, none, eso2]
      omega: [0.0, 60.0, 0.0, 60.0]
    controller:
      law: sccdc
    sccdc:
      k: [8.0, 8.0, 8.0, 8.0]
      b: [1.0e-9, 1.0e-8, 1.0e-6, 1.0e-7]
      L: [0.5, 1.5, 1.5, 3.5]
    fnrcdc:
      k: [8.0, 8.0, 8.0, 8.0]
    flc:
      k: [8.0, 8.0, 8.0, 8.0]
    rfc:
      k: [8.0, 8.0, 8.0, 8.0]
    sweep:
      mass_scale: [0.8, 1.2]
      constants:
        d2: [0.25, 0.5]
        d4: [1.0, 2.0]
