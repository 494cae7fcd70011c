# Controller output: normalised valve drive per valve, before dither and DAC conversion.
# 1.0 is full rated spool current (+1 A = +10 V into the Escon 24/2, K_mc = 0.1 A/V).
std_msgs/Header header
uint64 period_index             # the hardware state period this command answers
string[] names                  # valve names, e.g. [leg_left]
float64[] drive                 # dimensionless, nominally [-1, 1]
