"""Estimation: the multi-rate, delayed Kalman filter, its models, and the stage the runner calls."""
