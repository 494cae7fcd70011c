# BBH1 bench leg (ch3): PI position control of the bench leg on config/bbh1.yaml, bench analysis.
scenario:
  description: BBH1 bench leg, PI position control (ch3, Table 3.11)
  params: [config/bbh1.yaml]
  runner: graph
  graph: bench
  analysis: bench
