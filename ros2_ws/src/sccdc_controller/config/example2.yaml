# Example 2 of Xu et al. (IEEE Access 2019), eq. (33): a one-link manipulator driven by a
# dc motor, x = (theta [rad], theta' [rad/s], i [A]), u [V]:
#   x1' = x2
#   x2' = (K_i/m) x3 - (b/m) x2 + d1,      d1 = -f_d/m, f_d = 0.15 sin(t) N m
#   x3' = (K_u/L) u - (R/L) x3 - (K_R/L) x2 + d2,   d2 = 0
# Channel 1 has no disturbance and no observer (eq. 36: alpha1 = x1d' - k1 z1); channel 2
# has the position-only observer of eq. (34); channel 3 the observer of eq. (4).
/**:
  ros__parameters:
    dt_s: 1.0e-4
    duration_s: 10.0
    plant:
      order: 3
      constants:
        m: 0.01      # inertia load [kg m^2]
        L: 0.05      # armature inductance [H]
        R: 2.5       # armature resistance [Ohm]
        K_i: 1.75    # torque constant [N m / A]
        K_u: 2.0     # electrical gain [-]
        K_R: 1.0     # back-emf coefficient [V s / rad]
        b: 0.1       # viscous friction [N m s / rad]
        f0: 0.15     # amplitude of the unmodelled torque f_d [N m]
        w_f: 1.0     # its frequency [rad/s]
      mu: ["1", "K_i/m", "K_u/L"]
      G: ["0", "-(b/m)*x2", "-(R/L)*x3 - (K_R/L)*x2"]
      delta: ["0", "-f0*sin(w_f*t)/m", "0"]
      x0: [0.4, 0.0, 0.0]
      k_c: [1.0, 10.0, 10.0]
      units: ["rad", "rad/s", "A"]
      substeps: 1
    reference:
      x1d: "0.5*sin(pi*t)"
    eso:
      kind: [none, eso3, eso2]
      omega: [0.0, 150.0, 100.0]
      l_position: [3.0, 3.0, 1.0]
      l: [2.0, 1.0]
    controller:
      law: sccdc
    watchdog:
      # real time only: the command while inputs are stale. zero, not hold: this motor
      # coasts to rest under u = 0, while a held input keeps driving it. Held for 1 s from
      # steady tracking (dt 5 ms), u took |x1| to 1.63 k_c1; u = 0 kept it at 0.15 k_c1
      # (tests/test_simulate.py::test_holding_the_input_drives_example2_out_of_its_constraint_while_zero_lets_it_coast
      # prints the two figures; the delay-5 case of tests/test_faults.py shows zero on the running loop).
      safe_mode: zero
    # The paper's printed SCCDC gains, b = (0.05, 0.6, 10), L = (1, 20, 25), are refused:
    #   sccdc check config/example2.yaml --set sccdc.b=[0.05,0.6,10] --set sccdc.L=[1,20,25]
    #   ERROR Assumption 2: rho0 = max|x1d| = 0.5 > k_c1 - L1 = 1 - 1 = 0; ...
    #   ERROR condition (2): |z3(0)| = |x3(0) - alpha2(0)| = 15557.7 is not < L3 = 25; ...
    # The omega1^4 damping of the position-only observer (eq. 36) makes b2 = 0.6 enormous.
    # Tuned: L1 = k_c1 - rho0, b scaled down, L2 and L3 inside k_c2 and k_c3.
    sccdc:
      k: [20.0, 30.0, 30.0]
      b: [1.0e-7, 5.0e-6, 1.0e-4]
      L: [0.5, 9.0, 9.0]
    fnrcdc:
      k: [20.0, 30.0, 30.0]
    flc:
      k: [20.0, 30.0, 30.0]
    rfc:
      k: [20.0, 30.0, 30.0]
    pi:
      kp: 9.526
      ki: 41.65
    report:
      first_figure: 8   # the paper numbers Example 2's figures 8-15
    sweep:
      duration_s: 4.0
      constants:
        m: [0.008, 0.012]
        b: [0.08, 0.12]
        K_i: [1.6, 1.9]
        f0: [0.075, 0.15]
        w_f: [0.5, 2.0]
      x0_lo: [0.3, -0.5, -0.5]
      x0_hi: [0.45, 0.5, 0.5]
      xe0_lo: [0.0, -1.0, -1.0]
      xe0_hi: [0.0, 1.0, 1.0]
