# Extended state observer output at one sample (paper eq. 4; eq. 34 for position-only ESOs).
std_msgs/Header header
# Sample counter of the publisher, +1 per message.
uint64 seq
# Sequence number of the PlantState this estimate is valid for.
uint64 state_seq
# Observer state, laid out as the core's EsoBank.state_names (e.g. xh1, xe1, xh2, xe2);
# xh_i in the unit of x_i, xe_i (estimate of Delta_i) in the unit of dx_i/dt.
float64[] q
# Estimates of the lumped disturbances Delta_1..Delta_n (0 for channels without ESO).
float64[] xe_hat
