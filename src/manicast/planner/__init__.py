"""Sampling-based MPC (STORM-style MPPI) for a 7-DoF arm around forecast humans."""
