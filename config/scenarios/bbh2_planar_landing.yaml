# BBH2 on the planar rig (x, y, pitch free), dropped from 5 mm while moving forward at the speeds of
# §5.3.3 / Fig 5.19 (-0.15, -0.08, 0.24 m/s, plus 0 and 0.08), hopping on the self_excited controller
# (Table 5.2, S = 0.03) from the first touchdown.  The estimator takes the body pitch from the IMU the
# simulator streams in each DAQ sample (sensors.imu_rate_hz, decoded by bbh_hw, PitchFilter) and
# estimates the CoG's forward velocity at touchdown (planted toe, first velocity_window_s of stance);
# the analysis compares it with the simulator's CoG velocity at the true touchdown (issue 4: 0.03 m/s).
# Only the first landing is scored: without the §5.3 balance controller the robot pitches up by
# ~0.5 rad in its first stance and falls at 0.67-0.97 s, so the run stops at 0.36 s, before its
# second landing (at 0.39 s with 0.24 m/s: the pitching robot bounces on its toe for < 60 ms, the toe
# slips, and the planted-toe estimate is 0.12 m/s off).
scenario:
  description: BBH2 planar rig, forward velocity at touchdown from the IMU and leg sensors (§5.3.2)
  params: [config/bbh2.yaml, config/controllers_bbh2.yaml, config/estimator_bbh2.yaml]
  runner: graph
  graph: estimator_chain
  analysis: landing
  sweep:
    parameter: /**.rig.initial_forward_velocity_m_s
    values: [-0.15, -0.08, 0.0, 0.08, 0.24]    # §5.3.3: -0.15, -0.08, 0.24 m/s; plus 0 and 0.08
overlay:
  /**:
    ros__parameters:
      robot:
        rig: planar                           # x, y and pitch free (§5.3)
      ground:
        friction_coefficient: 10.0            # §5.3.2.3: "sufficient friction at the ground to avoid the robot foot slipping"
  bbh_sim:
    ros__parameters:
      duration_s: 0.36                        # the first stance (touchdown 0.032 s, lift-off ~0.28 s) and its lift-off HopEvent
  bbh_hw:
    ros__parameters:
      imu_backend: sim                        # decode DaqSample.imu_serial (lock-step IMU)
  bbh_estimator:
    ros__parameters:
      use_imu: true                           # planar rig: the body pitches
  bbh_controller:
    ros__parameters:
      input: hopper_state
      controller: self_excited
      self_excited:
        saturation_limit: 0.03                # §5.2.3: the largest S of Fig 5.16
        engage_s: 0.0                         # hop from the first touchdown
        bias_window_s: 0.0
      switchable_controllers: [pi_position, modal, sine_excitation]   # declares the keys of config/bbh2.yaml and config/controllers_bbh2.yaml
