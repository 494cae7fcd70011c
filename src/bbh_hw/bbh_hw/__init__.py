"""Hardware I/O node: DAQ volts and counts to SI state, valve commands to analog outputs, safety."""
