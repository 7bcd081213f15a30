# What an operator watches: backstepping errors, barriers, margins (paper Theorem 1).
std_msgs/Header header
# Sample counter of the publisher, +1 per message.
uint64 seq
# Sequence number of the PlantState this status refers to.
uint64 state_seq
# Name of the law that answered this sample: sccdc, fnrcdc, flc, rfc or pi, "flc (fallback)"
# once the observer diverged, safe-hold or safe-zero in the watchdog's safe mode.
string controller
# The command sent for this sample (NaN when none was sent).
float64 u
# Backstepping errors z_1 = x_1 - x_1d, z_i = x_i - alpha_{i-1}; units of x_i.
float64[] z
# Barriers L_i of the BLF (empty for laws without barriers); units of x_i.
float64[] barrier
# Constraint margins k_ci - |x_i|; negative means violated; units of x_i.
float64[] margin
# BLF value V_n = sum_i (b_i/2) log(L_i^2/(L_i^2 - z_i^2)) (NaN-free; 0 for laws without BLF).
float64 blf
# True while every |z_i| < L_i and every |x_i| <= k_ci.
bool feasible
# True when some |x_i| > k_ci at this sample.
bool violation
# Empty while the law runs; otherwise why it stopped (e.g. "barrier crossed: |z2| = ...").
# A lockstep run ends with the first status that carries a failure.
string failure
