"""Experiments over many runs: compare, tune-kf, batch, their executors, and the thesis's kf-test."""
