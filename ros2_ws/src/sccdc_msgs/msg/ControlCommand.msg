# Control input u applied with zero-order hold until the next command.
std_msgs/Header header
# Sample counter of the publisher, +1 per message.
uint64 seq
# Sequence number of the PlantState this command was computed from.
uint64 state_seq
# Control input u, in the plant's input unit (Example 2: V).
float64 u
