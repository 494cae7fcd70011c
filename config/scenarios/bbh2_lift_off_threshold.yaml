# BBH2 self-excited hopping lift-off threshold (thesis §5.2.2 eqs 5-36..5-38, §5.2.3): S swept
# finely on the full model, through the graph of bbh2_self_excited (sim -> hw -> estimator ->
# controller on the estimator's HopperState -> hw -> sim), one recording per S.  Reported beside
# the describing-function S_t = 0.0133, from the estimator's l_s and from the simulator's.
# `./bbh run bbh2_lift_off_threshold --in-process` runs the same sweep without ROS (HopperLoop).
scenario:
  description: BBH2 lift-off threshold of self-excited hopping, fine S sweep (eqs 5-36..5-38)
  params: [config/bbh2.yaml, config/controllers_bbh2.yaml, config/estimator_bbh2.yaml]
  runner: graph
  graph: estimator_chain
  analysis: lift_off_threshold
  analysis_start_s: 12.0                      # near the threshold the hops build up slowly (S = 0.004: no lift-off over 3.5-8 s, 95 % of cycles over 12-20 s)
  sweep:
    parameter: bbh_controller.self_excited.saturation_limit
    values: [0.002, 0.003, 0.0035, 0.004, 0.0045, 0.005, 0.006, 0.0075, 0.010, 0.0133, 0.020]   # threshold near S_t / lever = 0.0132 / 3.48 (README "Scenarios")
overlay:
  bbh_sim:
    ros__parameters:
      duration_s: 20.0
  bbh_controller:
    ros__parameters:
      input: hopper_state                     # as bbh2_self_excited: the controller reads the estimator
      controller: self_excited
      self_excited:
        engage_s: 2.0                         # as bbh2_self_excited
        bias_window_s: 0.5                    # as bbh2_self_excited
      switchable_controllers: [pi_position, modal, sine_excitation]   # as bbh2_self_excited
