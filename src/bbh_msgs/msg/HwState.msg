# Sensor readings of one control period converted to SI by bbh_hw.
std_msgs/Header header
uint64 period_index
sensor_msgs/JointState joints       # actuator positions [m] (0 = mid-stroke) and joint angles [rad]
sensor_msgs/FluidPressure[] pressures  # piston-side pressures [Pa], header.frame_id names the actuator
string fault                        # empty when healthy, otherwise the latched fault cause
sensor_msgs/Imu[<=1] imu            # newest body IMU reading (header.stamp: the period whose sample
                                    # completed it); empty before the first one or without an IMU
