# adf_vio estimator configuration for EuRoC-like stereo-inertial data (the defaults).
# Every parameter: its meaning, unit and default. Load with `adf-vio run SRC --config FILE`;
# a missing key keeps its default, an unknown key is an error that lists the valid keys.
# The calibration (cameras, IMU noise densities) comes from the dataset's sensor.yaml files;
# the noise entries below scale or override the IMU densities.
# 'ekf' (linearisation) or 'ukf' (moment matching, cubature rule). Default: 'ukf'.
prediction: 'ukf'
# 'ekf', 'ukf' (moment matching of the visual measurement) or 'hybrid' (ukf until
# ``hybrid_frames`` frames have passed, ekf after). Default: 'ekf'.
update: 'ekf'
# Frames of moment-matching update in hybrid mode [-]. Default: 40.
hybrid_frames: 40
# The moment-matching prediction's cubature rule: 'augmented' (the paper's, over the whole
# state and the noise: points at sqrt(d_imu + d_trail + s) = sqrt(177) stds with a full trail),
# 'imu' (over the IMU block and the noise: sqrt(37)), or 'tangent' (as 'imu', the attitude's
# points as rotation vectors through the exponential map: sqrt(36)). Default: 'tangent'.
ukf_rule: 'tangent'
# The prediction rule's sigma-point distance in stds (0: the cubature rule's sqrt(n), 6 for
# 'tangent'; sqrt(3): a Gaussian's fourth moment along each axis, the centre weight negative;
# the paper's rule is 'augmented' at 0). Default: sqrt(3).
ukf_spread: 1.7320508075688772
# 'midpoint' (the mean of consecutive samples over their interval, second order) or 'forward'
# (each sample held until the next one). Default: 'midpoint'.
imu_integration: 'midpoint'
# BLAS threads of the process, set when an Estimator is built (0: leave as is). The filter's
# matrices are small; multithreaded OpenBLAS made the test suite 15x slower on the 2-core machine
# (7 min 52 s vs 30 s). Default: 1.
blas_threads: 1
# OpenCV threads of the process, set when an Estimator is built (0: leave as is, OpenCV's own
# pool). On the idle 2-core machine, results equal: the pool ran `adf-vio run` 15 % faster
# (wall) for 17 % more CPU and halved vio_node's latency p95 (65 -> 33 ms) at the same CPU; 1 is
# the frugal choice on a machine with no core to spare. Default: 0.
opencv_threads: 0
# Gravity magnitude [m/s^2]. Default: 9.81.
gravity: 9.81

# IMU noise model: the calibration's densities (or these overrides) times the scales.
noise:
  # Gyroscope white noise [rad/s/sqrt(Hz)]; <= 0 takes the calibration. Default: -1.0.
  gyro_noise_density: -1.0
  # Accelerometer white noise [m/s^2/sqrt(Hz)]; <= 0: calibration. Default: -1.0.
  accel_noise_density: -1.0
  # Gyro bias random walk [rad/s^2/sqrt(Hz)]; <= 0: calibration. Default: -1.0.
  gyro_random_walk: -1.0
  # Accel bias random walk [m/s^3/sqrt(Hz)]; <= 0: calibration. Default: -1.0.
  accel_random_walk: -1.0
  # Factor on the two white-noise densities [-]. Default: 2.0.
  noise_scale: 2.0
  # Factor on the gyro random walk [-]. 20: the real V1_01_easy gyro bias wanders (y 0.017-0.025
  # rad/s between 20 s windows), and 2 left its orientation over-confident (semi-real
  # projections, 30 s from 0 s / 60 s: orientation NEES 7.5 / 5.6 at 10, 2.3 / 3.9 at 20).
  # Default: 20.0.
  gyro_random_walk_scale: 20.0
  # Factor on the accelerometer random walk [-]. 1: the slow accelerometer error of the real
  # V1_01_easy stream is bounded, and accel_markov_std models it; a random walk loose enough for
  # it (x20) let the bias of the synthetic flights wander (V1_02_medium RMS ATE 0.0317 m, median
  # of 5 perturbed runs; 0.0238 m with x1 and the Gauss-Markov term). Default: 1.0.
  accel_random_walk_scale: 1.0
  # Rotor vibration as a white gyro noise [rad/s/sqrt(Hz)], added in quadrature to the scaled
  # density (0: none). 2e-3: the real V1_01_easy gyro residual is not white: averaged over T its
  # std times sqrt(T) (the density of a white noise with that average) is 0.9-1.2e-3 at
  # T = 50 ms but 1.8-2.0e-3 (worst axis, y) at 0.5-2 s, the time over which tracks and trail
  # constrain the attitude (12x the datasheet's 1.7e-4). The former 1.1e-3 (its 50 ms value)
  # left the vibrating V1_02_medium over-confident (position NEES 7.7, RMS ATE 0.042 m; 2e-3:
  # 5.0, 0.036 m). Default: 0.002.
  gyro_vibration: 0.002
  # The same for the accelerometer [m/s^2/sqrt(Hz)]. 0.02: V1_01_easy's 0.09 m/s^2 over 50 ms
  # times sqrt(0.05 s); 10x the datasheet's 0.002. Default: 0.02.
  accel_vibration: 0.02
  # Std of a slow, bounded accelerometer error c_a beside the bias (a first-order Gauss-Markov
  # process, three more states) [m/s^2] (0: none). 0.05 with a time constant of 5 s: the real
  # V1_01_easy residual against its ground truth, averaged over 2 / 5 / 20 s, exceeds the
  # simulated IMU error (vibration and datasheet random walks) by 0.020 / 0.014 / 0.005 (x),
  # 0.056 / 0.051 / 0.034 (y) and 0.043 / 0.036 / 0.007 m/s^2 (z), about g dtheta of a 0.3 deg
  # attitude wander of the ground truth; this process gives 0.047 / 0.043 / 0.031 m/s^2.
  # Default: 0.05.
  accel_markov_std: 0.05
  # Its time constant [s]. Default: 5.0.
  accel_markov_time: 5.0

# Start-up.
init:
  # Accelerometer samples averaged for the gravity direction [-]. Default: 20.
  gravity_samples: 20
  # The start-up window also ends once its samples span this long [s]. Default: 0.1.
  gravity_window: 0.1
  # Below this accel std over the window the start counts as at rest [m/s^2]. Default: 0.3.
  static_accel_std: 0.3
  # ... and below this gyro std per axis [rad/s] ... Default: 0.02.
  static_gyro_std: 0.02
  # ... and the mean rate below this [rad/s] (it includes the gyro bias: EuRoC's is 0.08 rad/s).
  # The IMU cannot tell rest from constant velocity, so 'at rest' only sets the gyro bias and the
  # attitude prior; the velocity starts broad and is pinned by the image-based zero-velocity
  # updates when the images are still. Default: 0.15.
  static_gyro_norm: 0.15
  # Initial velocity std [m/s] (the paper: var 1e-6 from a known rest). Default: 1.0.
  velocity_std: 1.0
  # Initial velocity in the body frame at the start [m/s] (3 numbers; zero by default: set it,
  # with ``velocity_std``, when the start velocity is known). Default: [0.0, 0.0, 0.0].
  velocity_body: [0.0, 0.0, 0.0]
  # Initial roll/pitch variance of each quaternion component at rest [-] (angle variance = 4x
  # this). Gravity from a static window is good to ~0.5 deg. Default: 2.5e-05.
  orientation_var: 2.5e-05
  # The same for a start in motion [-] (the paper: 1e-3). Default: 0.001.
  orientation_var_moving: 0.001
  # Extra variance of the yaw-rotating quaternion direction [-]. Default: 1.0e-06.
  yaw_var: 1.0e-06
  # Initial gyro bias std [rad/s]. Default: 0.03.
  gyro_bias_std: 0.03
  # Initial accel bias std [m/s^2]. 0.4: the real V1_01_easy ADIS16448 reads (-0.02, 0.37,
  # 0.07) m/s^2 above its ground truth's specific force over the whole flight (a bias, or an
  # accelerometer misalignment of 2 deg); 0.1 made it a 3.7-sigma value and the tilt at start-up
  # over-confident. Default: 0.4.
  accel_bias_std: 0.4
  # Initial std of the diagonal T_a [-]. Default: 0.005.
  accel_scale_std: 0.005
  # When the start is at rest (IMU window quiet, confirmed by still images at the second frame),
  # measure the gyro bias with the window's mean rate. Default: true.
  gyro_bias_from_rest: true
  # The std of that measurement [rad/s]. Default: 0.002.
  gyro_bias_std_rest: 0.002
  # Before the first track updates, measure the displacement between the first frame and frame
  # ``visual.min_observations`` from the tracks seen in stereo at both, and apply it to the trail
  # (it corrects the start velocity; ungated: :mod:`adf_vio.vio.stereo_start`). Default: true.
  stereo_velocity: true

# Pose trail (HybVIO-like slots).
trail:
  # Number of past poses in the state [-] (HybVIO: 20). Default: 20.
  size: 20
  # How many of them are the most recent frames; the others keep older poses at growing spacing
  # for a longer baseline [-]. Default: 14.
  recent: 14

# Visual update.
visual:
  # Feature position noise std [px]. The front end's errors are not independent per
  # observation: against ground-truth poses a KLT track's residuals have a lag-1 correlation of
  # 0.88 (EuRoC-like bags MH_01, V1_02), smallest mid-track and largest at its ends (a drift), so
  # 1.0 px (their RMS, 0.7-1.0 px per axis) made the filter over-confident (V1_02 position NEES
  # 12.8); 1.5 px with 4 frames per track gives 3.2 / 6.4 / 1.6 on MH_01 / V1_02 / V2_01 at the
  # same ATE. Default: 1.5.
  pixel_sigma: 1.5
  # Chi-square innovation gate probability [-] (HybVIO: 0.95). Default: 0.95.
  chi2_prob: 0.95
  # Successful track updates per frame at most [-] (HybVIO EuRoC: 20). Default: 20.
  max_updates: 20
  # Frames a track needs before it is used [-]. Default: 3.
  min_observations: 3
  # A track this long is used (and restarted) even if still tracked. Default: 12.
  max_track_length: 12
  # Frames of a track used in its update at most, evenly spaced with the first and the last (0:
  # all) [-]; bounds the update cost, and limits the over-counting of a track's correlated
  # errors (see ``pixel_sigma``). Default: 4.
  max_frames_per_track: 4
  # Triangulated depth in every observing camera at least [m]. Default: 0.2.
  min_depth: 0.2
  # ... at most [m]. Default: 60.0.
  max_depth: 60.0
  # Angle between the extreme observation rays at least [rad]. Default: 0.005.
  min_parallax: 0.005
  # Gauss-Newton iterations of the triangulation [-]. Default: 3.
  triangulation_iterations: 3
  # Triangulated point rejected above this RMS reprojection [px]. Default: 4.0.
  max_reprojection_px: 4.0
  # For this many frames after start-up the reprojection check is off (the chi-square gate
  # stays) and each track is linearised at the state the updates before it left (no batch):
  # starting in motion, the trail poses are off by centimetres per frame or more until the
  # velocity is known, and a batch linearised at a prior that far off makes the first updates
  # over-confident [-]. Default: 10.
  startup_frames: 10
  # Use right-camera observations (stereo) [-]. Default: true.
  use_right: true
  # Linearise all of a frame's candidate tracks at once, at the frame's prior state (vectorised;
  # the sequential updates correct each innovation to first order); False relinearises each track
  # after the previous update [-]. Default: true.
  batch_linearize: true
  # With batch_linearize, how many candidates beyond max_updates are linearised (replacements for
  # rejected tracks) [-]. Default: 10.
  spare_candidates: 10
  # In the moment-matching update, re-triangulate the point at every sigma point (PIVO's X(x))
  # instead of keeping the mean's triangulation [-]. Default: false.
  ukf_retriangulate: false
  # In the moment-matching update, keep the mean's triangulated point fixed in the body frame of
  # the track's first observing slot instead of fixed in the world [-]. Default: true.
  ukf_anchor: true
  # In the moment-matching update, place the slots' sigma points in their tangent space
  # (attitudes as rotation vectors composed with the mean) instead of additive offsets on the four
  # quaternion numbers [-]. Default: false.
  ukf_tangent: false
  # The moment-matching update's sigma-point distance in stds (0: the cubature rule's sqrt(n), n
  # the involved slots' dimension, up to 11-12; sqrt(3) as the prediction's). Default: sqrt(3).
  ukf_spread: 1.7320508075688772
  # Random-walk std per frame of a track's pixel position, common to both cameras (KLT drift: the
  # tracked point slides over the texture and the stereo match follows it), added to
  # ``pixel_sigma`` in each track's measurement covariance [px] (0: white errors only).
  # Default: 0.0.
  track_drift: 0.0

# Zero-velocity detection and updates.
zupt:
  # Apply zero-velocity pseudo-measurements when stationary. Default: true.
  enabled: true
  # Median feature motion between frames below this is still [px]. Default: 0.3.
  pixel_threshold: 0.3
  # ... and the mean gyro norm over the frame interval below [rad/s]. Default: 0.05.
  gyro_threshold: 0.05
  # Std of the zero-velocity pseudo-measurement [m/s]. Default: 0.01.
  velocity_sigma: 0.01

# Health checks that reset the filter.
health:
  # Fewer tracked features than this counts as 'lost' [-]. Default: 8.
  min_tracks: 8
  # Reset after being lost this long [s]. Default: 2.0.
  max_lost_s: 2.0
  # Reset when the position std exceeds this [m]. Default: 50.0.
  max_position_std: 50.0

# Online camera-IMU time offset (on by default) and extrinsics (off) (docs/REAL_SENSORS.md).
online_calibration:
  # Estimate the camera-IMU time offset td (camera stamp + td = IMU clock time of the image);
  # outputs are then stamped at the IMU clock's time of the frame, and each frame waits for
  # the IMU to pass stamp + td + 25 ms (false: a synchronised rig's lowest latency).
  # Default: true.
  estimate_time_offset: true
  # Estimate a correction of the camera rig's pose in the body (T_BS of both cameras, the
  # stereo baseline kept). Default: false.
  estimate_extrinsics: false
  # The initial td [s] (the prior's mean). Default: 0.0.
  time_offset_s: 0.0
  # Prior std of td [s]. Default: 0.02.
  time_offset_std_s: 0.02
  # Prior std of each axis of the extrinsic rotation correction [deg]. Default: 2.0.
  rotation_std_deg: 2.0
  # Prior std of each axis of the extrinsic translation correction [m]. Default: 0.02.
  translation_std_m: 0.02

# Online IMU noise estimation (docs/REAL_SENSORS.md).
adaptive_noise:
  # Learn the gyro's and the accelerometer's white-plus-vibration densities per body axis from
  # the IMU's own residual (the second difference of its samples) while the filter runs, as a
  # factor on the noise group's densities. On: on the three flights with a datasheet-white IMU
  # the median RMS ATE of five perturbed runs came within 5 % of the clean-IMU preset's
  # (0.0072 / 0.0199 / 0.0064 m against 0.0069 / 0.0214 / 0.0061), and on a vibrating IMU it
  # keeps the vibrating-MAV values (docs/REAL_SENSORS.md). Default: true.
  enabled: true
  # Time constant of the learned densities [s]. Default: 2.0.
  time_constant_s: 2.0
  # Over this long after the start the factor's logarithm is ramped from 0 (the configured
  # noise) to the learned value [s] (0: at once). Default: 3.0.
  warmup_s: 3.0
  # Lower bound of the factor on the configured densities [-]. 0.1 takes the vibrating-MAV
  # values (2e-3, 0.02) to about the datasheet's times noise_scale. Default: 0.1.
  min_scale: 0.1
  # Upper bound of the factor [-]. 1: the configured (vibrating-MAV) densities are the ceiling,
  # the learning lowers them where the IMU shows it is cleaner. Default: 1.0.
  max_scale: 1.0
  # When the start-up window is at rest, start from its samples' spread (std * sqrt(dt) per
  # axis: the white noise plus any vibration) instead of the configured densities.
  # Default: true.
  startup_prior: true
  # The gyro random walk and the accelerometer's Gauss-Markov std take the same factor per axis
  # (the vibrating-MAV defaults pair the vibration with a looser bias model, which costs on a
  # clean IMU). Default: true.
  scale_slow_terms: true

# Options of the visual front end (defaults tuned on EuRoC 752x480 at 20 Hz).
frontend:
  # Target number of live tracks [-]. Default: 180.
  max_features: 180
  # Minimum distance between a new corner and any other track [px]. Default: 20.0.
  min_distance_px: 20.0
  # Shi-Tomasi quality relative to the best corner of the image [-]. Default: 0.001.
  quality_level: 0.001
  # Absolute floor on the Shi-Tomasi score of a new corner, as ``cv2.cornerMinEigenVal`` computes
  # it on the detection image (8-bit input; 2e-4 keeps the carpet texture of EuRoC and rejects
  # flat, black or blurred areas) [-]. Default: 0.0002.
  min_corner_eigenvalue: 0.0002
  # Shi-Tomasi block size [px]. Default: 3.
  block_size: 3
  # Pyramid level the corners are detected on (0: full resolution, 1: half, about 4x faster; the
  # corners are then tracked at full resolution) [-]. Default: 1.
  detect_level: 1
  # Columns of the detection grid (bucketing) [-]. Default: 8.
  grid_cols: 8
  # Rows of the detection grid (bucketing) [-]. Default: 5.
  grid_rows: 5
  # Detect new corners when fewer than this fraction of ``max_features`` tracks are live [-]
  # (1.0: every frame). Default: 0.95.
  detect_threshold: 0.95
  # Tracks closer than this to the image border are dropped [px]. Default: 5.
  border_px: 5
  # Lucas-Kanade window side of the temporal tracking [px] (odd; 15 drifts less than 21 on the
  # synthetic flight, 0.94 vs 1.14 px at the 90th percentile after 3 frames, and costs ~20 %
  # less). Default: 15.
  lk_window_px: 15
  # Pyramid levels above the full image [-] (4: a 33 px image motion keeps 95 % of the tracks
  # without a rotation prior, 3 keeps 56 %). Default: 4.
  lk_levels: 4
  # LK iterations per level [-]. Default: 20.
  lk_max_iterations: 20
  # LK convergence threshold on the update [px]. Default: 0.03.
  lk_epsilon: 0.03
  # LK minimum eigenvalue of the spatial gradient matrix (OpenCV ``minEigThreshold``, normalised
  # by the window area) [-]. Default: 0.0001.
  lk_min_eigenvalue: 0.0001
  # Forward-backward error above which a temporal track is dropped [px]. Default: 0.5.
  fb_threshold_px: 0.5
  # Pyramid levels of the backward LK pass, which starts at the track's previous position (as
  # VINS-Fusion's reverse check) [-]. Default: 1.
  fb_lk_levels: 1
  # Run the temporal 5-point RANSAC. Default: true.
  ransac: true
  # RANSAC inlier threshold (distance to the epipolar line, in undistorted pixels) [px]. Default:
  # 1.0.
  ransac_threshold_px: 1.0
  # RANSAC confidence [-]. Default: 0.99.
  ransac_confidence: 0.99
  # Skip RANSAC when the median track flow is smaller [px]. Default: 1.0.
  ransac_min_parallax_px: 1.0
  # With a rotation prior, use the 2-point RANSAC on the translation (HybVIO; robust when the
  # motion is mostly rotation, where the 5-point solver is degenerate); the 5-point solver
  # remains the fallback. Default: true.
  ransac_two_point: true
  # Random pairs tried by the 2-point RANSAC [-]. Default: 64.
  ransac_two_point_hypotheses: 64
  # Match tracks into cam1. Default: true.
  stereo: true
  # Pyramid levels of the stereo LK of tracks without a stereo depth, run from each depth
  # hypothesis in turn (a 1D search along the epipolar line; on EuRoC 0 levels and several
  # hypotheses match ~30% more points than 2-3 levels from one seed, which get lost on the
  # repeated texture) [-]. Default: 0.
  stereo_lk_levels: 0
  # Pyramid levels of the stereo LK for tracks matched before, whose seed is the projection at
  # their last stereo depth [-]. Default: 0.
  stereo_lk_levels_seeded: 0
  # Window side of the stereo LK [px] (odd). Default: 21.
  stereo_lk_window_px: 21
  # Iterations per level of the stereo LK (its seed is close, and the points that do not converge
  # are occluded or out of view: capping the iterations bounds their cost) [-]. Default: 10.
  stereo_lk_max_iterations: 10
  # Depth used to seed the stereo LK when nothing better is known [m]. Default: 3.0.
  stereo_depth_guess_m: 3.0
  # Further depths tried, in order, for a track without a stereo depth that the median-depth seed
  # did not match [m]. Default: [0.6, 1.2, 6.0].
  stereo_depth_hypotheses_m: [0.6, 1.2, 6.0]
  # A track whose stereo matching failed in 2 or more consecutive frames is only retried every
  # this many frames (saves time on points occluded in or out of cam1's view) [frames]. Default:
  # 4.
  stereo_retry_interval: 4
  # Maximum distance of a cam1 match to the epipolar line of its cam0 point, in undistorted cam1
  # pixels [px]. Default: 1.5.
  stereo_epipolar_threshold_px: 1.5
  # Maximum left->right->left error [px]. Default: 1.0.
  stereo_lr_threshold_px: 1.0
  # Matches triangulated closer than this are rejected [m]. Default: 0.1.
  stereo_min_depth_m: 0.1
  # Image equalisation before tracking, one of 'none', 'hist' (global), 'clahe' (contrast-limited
  # adaptive, 8x8 tiles, as VINS-Fusion's EuRoC configuration). 'clahe': Lucas-Kanade assumes
  # constant brightness, and an auto-exposure step (or a gain that differs between the cameras)
  # shifts every track by pixels; on the bench's hard V1_02_medium (15 % exposure steps) the
  # tracks around a step were off by 5-47 px RMS against the true poses and the run drifted
  # (RMS ATE 0.079 m); CLAHE gives 0.7 px there, as on the plain images (0.044 m). It costs
  # ~3 ms CPU per stereo frame. 'hist' equalises each image on its own histogram, which changes
  # with the view, and did worse (0.104 m). Default: 'clahe'.
  equalize: 'clahe'
  # CLAHE clip limit [-]. Default: 2.0.
  clahe_clip_limit: 2.0
  # Smooth shading removed before the equalisation: each image divided by its local mean
  # brightness, a Gaussian of this std [px] (the gain at most 4), scaled to 128 (0: off; else
  # at least 8).
  # Vignetting is fixed in the image while the scene moves through it, so a tracked patch
  # brightens or darkens from frame to frame and Lucas-Kanade (no gain in its model) slides;
  # CLAHE's 8x8 tiles leave most of it. ~1.5 ms CPU per 752x480 image. Default: 30.0.
  shading_sigma_px: 30.0
  # Image intensity standard deviation below which a frame is flagged ``low_texture`` (black,
  # blank or blurred to nothing) [gray levels]. Default: 3.0.
  low_texture_std: 3.0
  # A left image identical to the previous one (a frozen or duplicated stream) gives no features
  # and the tracks continue under new ids; False: it is tracked like any other frame (zero flow),
  # e.g. for noise-free renders at rest. Default: true.
  drop_frozen: true
  # Stereo frames whose images are checked and equalised ahead, in one more thread, where a
  # stream is read (`adf-vio run` and its tracking process; not vio_node, whose frames arrive
  # as messages); 0: in the tracking thread. The results are the same: CLAHE releases the GIL
  # (60 s bags, idle machine: 1.08x the speed in one process and with --track-process).
  # Default: 2.
  equalize_ahead: 2
