# Simulator ground truth for one control period (validation only: never fed to a controller).
std_msgs/Header header
uint64 period_index
string[] actuator_names
float64[] piston_position_m         # 0 at mid-stroke, + = extension
float64[] piston_velocity_m_s
float64[] piston_pressure_pa        # P_c, full-piston chamber
float64[] valve_outlet_pressure_pa  # P_a (BBH1 accumulator) / P_v (BBH2 valve outlet)
float64[] spool_position            # normalised spool displacement X in [-1, 1]
float64[] valve_flow_m3_s           # Q_v, + into the piston side
float64[] friction_force_n          # F_f (eq 3-4)
float64[] hydraulic_force_n         # F_h (eq 3-1)
float64[] valve_drive_a             # motor-controller current after the K_mc gain [A]
