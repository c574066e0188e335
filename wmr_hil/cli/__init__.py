"""The front ends: the ``wmr-hil`` command (run, compare, plot, validate, bridge, drives,
fmu, campaign), its flag checks, figures, studies and ``validate``.

Sits on top: may import everything; nothing below imports it.
"""
