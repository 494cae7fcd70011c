# Sensor readings of one control period converted to SI by bbh_hw.
std_msgs/Header header
uint64 period_index
sensor_msgs/JointState joints       # actuator positions [m] (0 = mid-stroke) and joint angles [rad]
sensor_msgs/FluidPressure[] pressures  # piston-side pressures [Pa], header.frame_id names the actuator
string fault                        # empty when healthy, otherwise the latched fault cause
bool has_imu                        # false until the first good IMU reading (or no IMU configured)
sensor_msgs/Imu imu                 # latest body IMU reading; header.stamp = when it was sampled
