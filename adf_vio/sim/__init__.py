"""Simulation: trajectories, synthetic IMU, the stereo renderer, the paper's 2D SLAM study."""
