"""Datasets in and trajectories out: EuRoC ASL, bags, calibration YAML, TUM, the merged stream."""
