# Preset: a vibrating MAV IMU (EuRoC's ADIS16448 on a flying drone), fixed noise.
# The noise values of the real-sensor round (docs/REAL_SENSORS.md), with the online noise
# estimate off. Use: adf-vio run SEQ --config config/mav.yaml (docs/REAL_SENSORS.md compares it
# with config/clean_imu.yaml and the adaptive default).
noise:
  noise_scale: 2.0
  gyro_random_walk_scale: 20.0
  accel_random_walk_scale: 1.0
  gyro_vibration: 0.002
  accel_vibration: 0.02
  accel_markov_std: 0.05
  accel_markov_time: 5.0
adaptive_noise:
  enabled: false
