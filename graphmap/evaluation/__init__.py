"""Trajectory evaluation: ATE, RPE, drift per segment length, and the Kümmerle et al. relation metric."""
