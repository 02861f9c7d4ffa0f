"""Drivers: the vehicle over MAVLink, cameras and frame sources, and the simulator.

Nothing here imports :mod:`mission`.
"""
