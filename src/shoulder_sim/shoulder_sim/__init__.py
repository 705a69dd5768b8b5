"""Simulation, scenario bringup, recording and reporting for the Hydraulic Shoulder."""
