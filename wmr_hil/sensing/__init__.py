"""The pure sensing side: sensor models (what a real robot measures), their specification,
the state estimator (EKF), statistical detection, fault isolation, and the controllers
that run on the estimate.

No I/O, no clock. May import ``wmr_hil.control`` and ``wmr_hil.exceptions``; nothing of the
seam, the fault layer, a bridge, the run, config or the CLI.
"""
