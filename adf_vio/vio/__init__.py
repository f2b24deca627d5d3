"""The VIO model: options, state and pose trail, IMU mechanization, front end, estimator."""
