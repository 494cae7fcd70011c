# BBH2 self-excited hopping (thesis §5.2.3, Figs 5.16 and 5.17): the robot stands on the modal
# position hold (legs at mid-stroke, hip at 45 deg) for 2 s after the 5 mm drop, then the
# self_excited controller engages on sim time (engage_s); the saturation S is swept.
# Graph: sim -> hw -> estimator -> controller (on the estimator's HopperState) -> hw -> sim.
scenario:
  description: BBH2 self-excited hopping, saturation S swept (§5.2.3, Fig 5.16)
  params: [config/bbh2.yaml, config/controllers_bbh2.yaml, config/estimator_bbh2.yaml]
  runner: graph
  graph: estimator_chain
  analysis: hopping
  analysis_start_s: 8.0                       # 6 s after engaging: steady state (hop frequency and l_s amplitude within 2% of the 8-20 s values, in-process)
  sweep:
    parameter: bbh_controller.self_excited.saturation_limit
    values: [0.0, 0.01, 0.02, 0.03]           # §5.2.3: S = 0 (Fig 5.17) and 0.01-0.03 (Fig 5.16)
  reference:
    hop_frequency_hz: {0.01: 2.25, 0.02: 2.15}   # §5.2.3: measured hopping frequencies
  trends: [amplitude_rises, frequency_falls]  # §5.2.3: l_s falls as S is reduced; 2.25 Hz at S = 0.01, 2.15 Hz at 0.02
overlay:
  bbh_sim:
    ros__parameters:
      duration_s: 14.0                        # 6 s of steady hopping (about 12 hops) after the build-up
  bbh_controller:
    ros__parameters:
      input: hopper_state                     # issue 4: the controller reads the estimator
      controller: self_excited
      self_excited:
        engage_s: 2.0                         # stand 2 s on the modal hold after the 5 mm drop, then hop (sim time)
        bias_window_s: 0.5                    # F_0 = mean leg force over the last 0.5 s of standing
      switchable_controllers: [pi_position, modal, sine_excitation]   # declares the keys of config/bbh2.yaml and config/controllers_bbh2.yaml
