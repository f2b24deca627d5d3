# Preset: a clean IMU whose noise is the datasheet's white noise (a hand-held rig, a ground
# robot, a good IMU on dampers), fixed noise: no vibration terms, the bias random walks x2 and
# no Gauss-Markov term (the noise model before the real-sensor round), the online noise
# estimate off. Use: adf-vio run SEQ --config config/clean_imu.yaml (docs/REAL_SENSORS.md).
noise:
  noise_scale: 2.0
  gyro_random_walk_scale: 2.0
  accel_random_walk_scale: 2.0
  gyro_vibration: 0.0
  accel_vibration: 0.0
  accel_markov_std: 0.0
adaptive_noise:
  enabled: false
