# Example 1 of Xu et al. (IEEE Access 2019), eq. (28): a second-order strict-feedback plant
#   x1' = 0.1 x1^2 + x2 + d1,   x2' = (1 + x1^2) u + 0.1 x1 x2 - 0.2 x1 + d2
# ROS 2 params-file layout: every node of the stack reads this file with
#   --ros-args --params-file config/example1.yaml
# and the offline tools (sccdc check | simulate) read the same parameters.
/**:
  ros__parameters:
    dt_s: 1.0e-4
    duration_s: 10.0
    plant:
      order: 2
      constants:
        a: 0.1                  # coefficient of x1^2 and x1 x2 in eq. (28)
        c: 0.2                  # coefficient of x1 in eq. (28)
        A1: 30.0                # amplitude of d1
        A2: 50.0                # amplitude of d2
        w_d: 3.141592653589793  # disturbance frequency [rad/s] (pi)
      mu: ["1", "1 + x1**2"]
      G: ["a*x1**2", "a*x1*x2 - c*x1"]
      delta: ["A1*sin(w_d*t)", "A2*sin(w_d*t)"]
      x0: [0.4, 20.0]
      k_c: [1.0, 40.0]
      substeps: 1
    reference:
      x1d: "0.5*sin(t)"
    eso:
      kind: [eso2, eso2]
      # the paper prints omega = (200, 300); see docs/paper-notes.md for why we observe faster
      omega: [2000.0, 1000.0]
      l: [2.0, 1.0]
    controller:
      law: sccdc
    # The paper's printed SCCDC gains, k = (40, 50), b = (3, 0.1), L = (1, 50), are refused:
    #   sccdc check config/example1.yaml --set sccdc.k=[40,50] --set sccdc.b=[3,0.1] \
    #     --set sccdc.L=[1,50] --set eso.omega=[200,300]
    #   ERROR Assumption 2: rho0 = max|x1d| = 0.5 > k_c1 - L1 = 1 - 1 = 0; ...
    #   ERROR condition (2): |z2(0)| = |x2(0) - alpha1(0)| = 28606.9 is not < L2 = 50
    # (with L1 = 0.5, |z2(0)| = 266702: the BLF term b1 omega1^2 z1 / (2 (L1^2 - z1^2)) dominates).
    # Tuned: L1 = k_c1 - rho0 (eq. 8); b scaled down so the BLF damping b_i omega_i^2 does not
    # drive |alpha1(0)| past what x2 may reach.
    sccdc:
      k: [75.0, 50.0]
      b: [2.5e-7, 2.5e-4]
      L: [0.5, 70.0]
    fnrcdc:
      k: [200.0, 300.0]
    flc:
      k: [200.0, 300.0]
    rfc:
      k: [200.0, 300.0]
    # Monte Carlo robustness study (sccdc sweep): what the true plant may differ by
    sweep:
      duration_s: 4.0
      constants:
        A1: [15.0, 30.0]
        A2: [25.0, 50.0]
        w_d: [1.5707963, 3.1415927]
        a: [0.08, 0.12]
        c: [0.16, 0.24]
      x0_lo: [0.3, 15.0]
      x0_hi: [0.42, 22.0]
      xe0_lo: [-2.0, -2.0]
      xe0_hi: [2.0, 2.0]
