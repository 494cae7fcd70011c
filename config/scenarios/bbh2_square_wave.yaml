# BBH2 leg position tracking with valve hysteresis (thesis §4.3.1, Figs 4.9-4.12): a 2 mm square
# wave on the average leg position through the coordinated (modal) controller, standing on the
# vertical rig, with the valve dither swept: none (Fig 4.9), the thesis' 10 % at 120 Hz (Fig 4.10)
# and 15 %.  The output variable is the average leg actuator position y_a (§4.3.1, Fig 4.12).
# Graph: sim -> hw -> estimator -> controller (on the estimator's HopperState) -> hw -> sim.
scenario:
  description: BBH2 square-wave tracking of the average leg position, dither swept (§4.3.1, Figs 4.9-4.12)
  params: [config/bbh2.yaml, config/controllers_bbh2.yaml, config/estimator_bbh2.yaml]
  runner: graph
  graph: estimator_chain
  analysis: tracking
  analysis_start_s: 4.0                       # from the second full square-wave period: the first half period starts from the settled stand
  sweep:
    parameter: bbh_controller.modal.dither_amplitude
    values: [0.0, 0.1, 0.15]                  # §4.3.1: without dither (Fig 4.9), 10 % at 120 Hz (Fig 4.10); 15 % beyond the backlash half-width
overlay:
  bbh_sim:
    ros__parameters:
      duration_s: 10.0                        # 3 square-wave periods (6 levels) after analysis_start_s
      settle_s: 1.5                           # extra spring/ground damping for 1.5 s: the robot stands still before the square wave
  bbh_controller:
    ros__parameters:
      input: hopper_state                     # the controller reads the estimator's actuator positions
      controller: modal                       # §4.3.1: the coordinated controller (Fig 4.11)
      demand:
        kind: square                          # Figs 4.9/4.10: square-wave position demand
        amplitude_m: 0.002                    # estimate: 2 mm, the amplitude of the §4.3.2 sine (the figures' scale is not in the text)
        frequency_hz: 0.5                     # estimate: 1 s per level, long enough for the stick-and-jump hunting to settle
        start_s: 2.0                          # stand on the hold for 2 s first
      switchable_controllers: [pi_position, sine_excitation, self_excited]   # declares the keys of config/bbh2.yaml and config/controllers_bbh2.yaml
