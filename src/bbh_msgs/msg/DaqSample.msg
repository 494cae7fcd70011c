# One sample of the data-acquisition board (Sensoray 526, thesis Table 3.10),
# exactly as the hardware delivers it: volts and raw counter values, no SI.
# Published by the simulator (standing in for the DAQ) or by bbh_hw's driver.
std_msgs/Header header          # stamp: sim or wall time at which the inputs were latched
uint64 period_index             # control period k (lock-step key; 1 kHz => t = k * 1 ms)
float64[] analog_in_v           # analog inputs, volts, +/-10 V range, one per ADC channel
uint32[] encoder_counts         # raw 24-bit quadrature counters (wrap at 2^24)
uint8[] imu_serial              # bytes the body IMU streamed on its serial line this period (Yost 3-Space
                                # ASCII, slots 0/38/39, thesis §3.1.3.4); empty between its samples
