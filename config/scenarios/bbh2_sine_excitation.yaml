# BBH2 sinusoid excitation (thesis §4.3.2, Figs 4.13-4.15): a 2 mm sine on the average leg
# position through the modal loop at 1, 2 and 3 Hz, after 2 s standing on the modal hold.
# Graph: sim -> hw -> estimator -> controller (on the estimator's HopperState) -> hw -> sim.
scenario:
  description: BBH2 sinusoid excitation, 2 mm through modal (§4.3.2, Figs 4.13-4.15)
  params: [config/bbh2.yaml, config/controllers_bbh2.yaml, config/estimator_bbh2.yaml]
  runner: graph
  graph: estimator_chain
  analysis: hopping
  analysis_start_s: 4.0                       # 2 s after the sine starts: at 3 Hz the second cycle of the build-up (3.7 s) stays 0.3 mm loaded, every cycle from 4 s lifts off
  sweep:
    parameter: bbh_controller.sine_excitation.frequency_hz
    values: [1.0, 2.0, 3.0]                # §4.3.2: 1, 2 and 3 Hz
  trends: [amplitude_rises]                 # Figs 4.13-4.15: l_s swings more towards the 3 Hz resonance
overlay:
  bbh_sim:
    ros__parameters:
      duration_s: 7.0
      settle_s: 1.5                           # extra spring/ground damping for 1.5 s: the robot stands still before the sine (§4.3.2)
  bbh_controller:
    ros__parameters:
      input: hopper_state                     # issue 4: the controller reads the estimator
      controller: modal                       # §4.3.1: stand on the position hold first
      switch_schedule: ["2.0=sine_excitation"]  # start the sine at t = 2 s (sim time)
      switchable_controllers: [pi_position, self_excited]   # declares the keys of config/bbh2.yaml and config/controllers_bbh2.yaml
