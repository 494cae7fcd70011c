# Analog outputs for one control period, as written to the DAC (Table 3.10).
std_msgs/Header header
uint64 period_index             # period k this command is applied over: [k dt, (k+1) dt)
float64[] analog_out_v          # volts, clamped to +/-10 V (Table 3.5), one per DAC channel
