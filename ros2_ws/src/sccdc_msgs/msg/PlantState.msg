# Measured state of an n-th order strict-feedback plant (paper eq. 1) at one sample.
# header.stamp: sample time (sim time in lockstep mode); header.frame_id: unused.
std_msgs/Header header
# Sample counter of the publisher, +1 per message; gaps, repeats and reordering reveal loss.
uint64 seq
# x_1..x_n as measured (with the configured noise), in the units of the example
# (Example 1: dimensionless; Example 2: rad, rad/s, A).
float64[] x
# The true x_1..x_n, for evaluation only: a simulator with measurement noise fills it; empty
# when x is the true state (a real plant leaves it empty).
float64[] x_true
# True lumped disturbances Delta_1..Delta_n at this sample (for evaluation only; a real
# plant leaves this empty). Units of dx_i/dt.
float64[] delta
# Input u held over the period that ended at this sample (0 at sample 0): what the plant
# really applied, after its actuator limits, so an observer needs no second stream to stay
# consistent with it.
float64 u_applied
