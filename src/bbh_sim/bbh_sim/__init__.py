"""Lock-step plant simulator node standing in for the BBH DAQ at the signal level."""
