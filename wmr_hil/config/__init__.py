"""Configuration: scenario, robot and controller files into typed, validated objects,
and the checks of what the user hands in (files, output paths, names, numbers).

May import the control and sensing sides, the seam and the floor; never the run, the CLI
or campaigns.
"""
