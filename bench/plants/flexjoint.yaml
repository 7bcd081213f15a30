# A flexible-joint robot (Spong's model), order 4: a link and a motor rotor coupled by a
# torsional spring of stiffness K. Not a shipped example: the plant the tuning benchmark
# and docs/tuning.md use as "a plant we do not ship".
#   x = (link angle [rad], link rate [rad/s], motor angle [rad], motor rate [rad/s]), u = motor torque [N m]
#   x1' = x2
#   x2' = (K/I) x3 - (MgL/I) sin x1 - (K/I) x1 + d2          (mu2 = K/I)
#   x3' = x4
#   x4' = (1/J) u + (K/J) (x1 - x3) + d4                     (mu4 = 1/J)
/**:
  ros__parameters:
    dt_s: 1.0e-3
    duration_s: 10.0
    plant:
      order: 4
      constants:
        I: 0.05     # link inertia [kg m^2]
        J: 0.02     # motor inertia [kg m^2]
        K: 5.0      # joint stiffness [N m / rad]
        MgL: 0.5    # gravity torque amplitude [N m]
        d2: 0.5     # link-side disturbance amplitude [rad/s^2]
        d4: 2.0     # motor-side disturbance amplitude [rad/s^2]
      mu: ["1", "K/I", "1", "1/J"]
      G: ["0", "-(MgL/I)*sin(x1) - (K/I)*x1", "0", "(K/J)*(x1 - x3)"]
      delta: ["0", "d2*sin(2*t)", "0", "d4*sin(3*t)"]
      x0: [0.0, 0.0, 0.0, 0.0]
      k_c: [1.0, 2.0, 2.0, 4.0]
      units: ["rad", "rad/s", "rad", "rad/s"]
      u_max: 2.0
      substeps: 2
    reference:
      x1d: "0.5*sin(t)"
    eso:
      kind: [eso2, eso2, eso2, eso2]
      omega: [60.0, 60.0, 60.0, 60.0]
    controller:
      law: sccdc
    # a first guess, refused by check: condition (2) fails at z4(0) (the coupling term
    # mu2 b2 z2 D3 / (b3 D2) with mu2 = K/I = 100). Found by hand in ten check/simulate
    # rounds (2026-12-15): b = [1e-9, 1e-8, 1e-6, 1e-7], k = [8, 8, 8, 8] with
    # reference.fade_s = 1: steady max |e| 1.14e-3 at max |u| 0.246 (docs/tuning.md)
    sccdc:
      k: [4.0, 4.0, 4.0, 4.0]
      b: [1.0e-6, 1.0e-6, 1.0e-6, 1.0e-6]
      L: [0.5, 1.5, 1.5, 3.5]
    fnrcdc:
      k: [4.0, 4.0, 4.0, 4.0]
    flc:
      k: [4.0, 4.0, 4.0, 4.0]
    rfc:
      k: [4.0, 4.0, 4.0, 4.0]
    sweep:
      duration_s: 5.0
      constants:
        I: [0.045, 0.055]
        J: [0.018, 0.022]
        K: [4.5, 5.5]
        MgL: [0.4, 0.6]
        d2: [0.25, 0.5]
        d4: [1.0, 2.0]
