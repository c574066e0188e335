"""The run: the fixed-rate loop (the only code that reads a clock), the clocks, stop
requests, recordings (CSV, MCAP), telemetry, child processes, and the runner that builds a
run from a scenario.

May import the control and sensing sides, the seam and config; never the CLI or campaigns.
"""
