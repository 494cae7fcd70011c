# Fragment for config/bbh2.yaml (the lead merges it into the controller node's section): parameters of
# the BBH2 controllers modal, sine_excitation and self_excited (ctrl helper).  Every value names its source.
# Actuator names follow the shared convention actuators.names: [left_leg, right_leg, hip].
bbh_controller:
  ros__parameters:
    switchable_controllers: [modal, sine_excitation, self_excited]  # issue 4: controllers of §4.3 / §5.2
    modal:
      leg_actuators: [left_leg, right_leg]      # §4.3.1: average = mean, roll = first - second (Fig 4.11)
      hip_actuator: hip                         # Paper 3 §15: hip actuator held by a PI loop (45 deg hip angle)
      average_kp_per_m: 320.0                   # Table 5.2: K_p of the BBH2 leg position loop
      average_ki_per_s_m: 120.0                 # Table 5.2: K_i of the BBH2 leg position loop
      roll_kp_per_m: 320.0                      # estimate: as the average loop (Table 5.2); Fig 4.11 gives no roll gains
      roll_ki_per_s_m: 120.0                    # estimate: as the average loop (Table 5.2)
      hip_kp_per_m: 150.0                       # estimate: no hip gain in the thesis (Paper 3 §15: "held by a PI controller" at 45 deg). Criterion: the hold must stay quiet under the leg dither. The §4.3.1 dither (120 Hz sampled at 1 kHz) repeats every 25 samples; through the 0.2 A valve backlash (Paper 3 Table 3) that puts a 40 Hz component on the leg valves, and with the leg gain 320 (Table 5.2) the hip locks onto it: a 40 Hz, +/-2 mm hip oscillation (1.0-1.2 mm rms above 15 Hz, standing, S = 0) that shakes the body (~3 mm ptp on l_s) and drains the hop. 250: 0.13, 200: 0.08-0.20, 150 and 100: 0.06 mm rms, the floor set by the legs' own dither motion; 150 is the largest of these at the floor. Without dither 320 is quiet (0.02 mm)
      hip_ki_per_s_m: 120.0                     # estimate: as the leg loop (Table 5.2)
      roll_demand_m: 0.0                        # §4.3.1: zero roll demand synchronises the legs
      hip_demand_m: 0.0                         # Paper 3 §15: 45 deg hip angle with the hip actuator at mid-stroke (estimator thigh_angle_at_mid_rad)
      output_limit: 1.0                         # §3.3.1: drive saturates at the rated valve current
      anti_windup_time_constant_s: 0.02         # estimate: as pi_position (§3.3.1 anti-windup, 20 control periods)
      dither_amplitude: 0.1                     # §4.3.1: dither 10 % of the maximum valve drive
      dither_frequency_hz: 120.0                # §4.3.1: dither at 120 Hz
    sine_excitation:
      amplitude_m: 0.002                        # §4.3.2: 2 mm sinusoidal average-position demand
      frequency_hz: 3.0                         # §4.3.2: 1, 2 and 3 Hz tested; 3 Hz = BBH2 resonance (Fig 4.15)
      offset_m: 0.0                             # §4.3.2: legs initially at mid-stroke
    self_excited:
      force_gain_m_per_n: 5.0e-3                # Table 5.2: K_u
      saturation_limit: 0.02                    # §5.2.3: S = 0.01 to 0.03 tested; above S_t = 0.0133 (eq 5-38) the robot hops
      high_pass_cutoff_rad_s: 1.885             # Table 5.2: omega_u
      kp_per_m: 320.0                           # Table 5.2: K_p
      ki_per_s_m: 120.0                         # Table 5.2: K_i
      offset_m: 0.0                             # Paper 3 §15: leg actuators initially controlled to mid-stroke
      engage_s: 0.0                             # estimate: engage at once; the BBH2 scenarios stand 2 s on the hold first (config/scenarios)
      bias_window_s: 0.0                        # estimate: F_0 from the engaging period; the scenarios average 0.5 s of standing
