"""Numerical core: vehicle, electromagnets, guideway, irregularity and time integration.

Imports numpy and scipy only, never rclpy; every quantity is in SI units.
"""
