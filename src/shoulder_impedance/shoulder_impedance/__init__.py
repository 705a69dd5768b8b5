"""Impedance control of the Hydraulic Shoulder."""
