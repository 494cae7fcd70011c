# Fragment for the controller node (bbh_controller): parameters of the BBH2 'three_part' balance controller
# (thesis §5.3.2, bbh_core/control/three_part.py; raibert helper).  Kept apart from controllers_bbh2.yaml because
# the controller node rejects keys of controllers it does not load: a graph that runs three_part lists this file
# after config/controllers_bbh2.yaml (which holds the shared modal.* loop) and adds three_part to
# switchable_controllers (or sets controller: three_part, input: hopper_state).  Every value names its source.
bbh_controller:
  ros__parameters:
    three_part:                                 # §5.3.2 balance while hopping (raibert helper); see control/three_part.py
      height_gain_1: 0.02                       # Table 5.3: K_h1 (eq 5-39)
      height_gain_2: 1.0                        # Table 5.3: K_h2 (eq 5-39)
      height_demand_m: 0.46                     # estimate: §5.3.2.1 h_d = 0.43 m is 30 mm above the thesis's l_0 = 0.4 m; the same 30 mm above this model's 0.430 m body-CoG-to-toe length at mid-stroke
      kp_per_m: 320.0                           # Table 5.3: K_p (eq 5-40)
      ki_per_s_m: 100.0                         # Table 5.3: K_i (eq 5-40)
      leg_length_m: 0.43                        # estimate: eq 5-42 l_0 (thesis 0.4 m) is the nominal virtual leg; the body CoG to the mean toe at mid-stroke, 45 deg hip, in config/bbh2.yaml
      velocity_gain_rad_s_per_m: 0.076          # estimate: eq 5-43 K_l not in Table 5.3; K_l = a / (g T_hop) with a = 0.25 (one-hop-delayed loop at its double root), T_hop = 1/3 s (§5.3.3: 3 Hz)
      velocity_demand_m_s: 0.0                  # §5.3.3: hopping on the spot; 0.24 forward, -0.08 / -0.15 backward (Fig 5.19)
      attitude_stiffness_n_m_per_rad: 1.0e+5    # Table 5.3: K_b1 (eq 5-46); only K_b1/K_b2 acts on the hydraulic hip
      attitude_damping_n_m_s_per_rad: 9.0e+3    # Table 5.3: K_b2 (eq 5-46)
      pitch_demand_rad: 0.0                     # §5.3.2.3: body held horizontal
      com_offset_m: [-0.0185, 0.0]              # estimate: whole-robot CoM from the body CoG at mid-stroke, 45 deg hip (config/bbh2.yaml masses; x puts the CoM over the toes, mechanism.body.com_m); y not used
      min_stance_s: 0.06                        # estimate: 40% of the ~0.15 s stance at 3 Hz (§4.3.2); shorter 'stances' are impact bounces (10-30 ms measured) whose 20 ms velocity fit is meaningless
      max_leg_angle_rad: 0.3                    # estimate: +/-17 deg touchdown angle, inside the +/-23 deg hip range (config/bbh2.yaml actuators.hip)
      attitude_bandwidth_rad_s: 40.0            # estimate: eq 5-46's fast pole K_b2 / I_b = 1.3e4 rad/s is not realisable; the hip oil column (B A_p^2 / V_t x 0.1 m crank^2 on I_b = 0.68 kg m^2) resonates at ~190 rad/s, so a fifth of that
      leg_angle_bandwidth_rad_s: 35.0           # estimate: eq 5-45 natural frequency sqrt(K_l1 / I_r), K_l1 = 100 N m/rad (Table 5.3), reduced leg-body inertia I_r = 0.083 kg m^2 (config masses: legs 0.095, body 0.68 about the hip)
      min_flight_s: 0.05                        # estimate: the unloaded leg spring rings at ~45 Hz (foot 0.125 kg) and crosses the estimator's 1 mm threshold in the first ~50 ms of flight (measured on the vertical rig); real flights are ~0.15 s (3 Hz hopping, §5.3.3)
      leg_return_time_constant_s: 0.02          # estimate: a step back to mid-length rings the leg spring; 20 ms still returns the leg within the ~0.15 s flight
      attitude_rate_gain: 0.5                   # estimate: 1.0 (the hip follows the whole measured body rotation, K_b2 -> infinity) chatters at ~25 Hz against the hip loop lag; half of it is stable
      velocity_integral_gain_rad_s_per_m: 0.038 # estimate: K_l / 2; not in the thesis. The articulated leg compresses along ~45 deg (heel turning about the toe), which pushes the CoM forward by ~0.16 m/s per stance with the toe under it (measured), so the neutral point is offset
      leg_overload_margin_m: 0.002              # estimate: a landing load above P_s (A_p - A_a) = 800 N per leg (Paper 3 Table 3) pushes the leg in against the open valve; recovering a 10 mm push-in at K_p = 320 1/m is a full-flow thrust that pumps uncontrolled energy. 2 mm = 0.64 drive at K_p, far above the 0.05 mm ramp-following error of eq 5-39
      initial_neutral_offset_rad: 0.0           # estimate: the velocity integral starts from the eq 5-41/5-42 neutral point
