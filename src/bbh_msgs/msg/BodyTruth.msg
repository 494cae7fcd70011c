# Simulator ground truth of the whole robot for rigs with a body, joints, springs or feet
# (validation and visualisation only: never fed to a controller).  World frame: x forward,
# y up, in the sagittal plane.  Arrays a rig does not have are empty.
std_msgs/Header header
uint64 period_index
bool has_body                           # false on rigs whose body is clamped or absent
geometry_msgs/Pose body_pose            # position.x/.y [m]; pitch [rad] as a rotation about +z
geometry_msgs/Twist body_twist          # linear.x/.y [m/s]; angular.z = pitch rate [rad/s]
sensor_msgs/JointState joints           # joint angles [rad] or slider positions [m], velocities
float64[] spring_extension_m            # per leg: extension coil spring (BBH2, §4.1)
float64[] heel_angle_rad                # per leg: heel joint angle
float64[] contact_tangential_force_n    # per foot, + = forward on the foot
float64[] contact_normal_force_n        # per foot, + = ground pushing up
float64[] foot_x_m                      # per foot, world frame
float64[] foot_y_m
bool[] in_contact                       # per foot
string[] energy_names                   # e.g. kinetic, gravity, spring, hydraulic
float64[] energy_j                      # [J], one per name
