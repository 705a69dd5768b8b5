"""Kinematics of the Hydraulic Shoulder: forward kinematics and the FK-based estimator."""
