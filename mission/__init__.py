"""Mission runtime: YAML missions run as a state machine over perception and drivers.

``mission`` is the only package that wires :mod:`perception` and
:mod:`drivers` together.
"""
