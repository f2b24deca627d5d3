"""Evaluation: trajectory alignment and metrics (ATE, RPE, NEES), the benchmark and its plots."""
