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
# The observer state of the next sample, less what its input and measurement add
# (EsoBank.compile_split): q_{k+1} = q_next + q_next_du * u_k + Gamma1 w(x_{k+1}, u_k), with
# u_k the input the plant applies until then (PlantState.u_applied of sample k+1). A
# controller with that sample in hand finishes the estimate itself and need not wait for
# the next one: a cycle one hop shorter. Laid out as q.
float64[] q_next
float64[] q_next_du
