"""The pure control side: signals, the robot's parameters and kinematics, reference
trajectories, the outer look-ahead law, the inner PID / i-PID, the fault observer, the
named controllers, the oracle and the tracking metrics.

No I/O, no clock, no globals. Imports nothing of wmr-hil but ``wmr_hil.exceptions``:
not the sensing side, the seam, the fault layer, a bridge, the run, config or the CLI.
"""
