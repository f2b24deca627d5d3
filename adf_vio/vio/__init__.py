"""The VIO model: options, state and pose trail, IMU mechanization, front end, estimator.

Public API (import from the submodules; this package imports nothing heavy)::

    from adf_vio.vio.options import Options, load_options, options_to_flat, options_from_flat
    from adf_vio.vio.estimator import Estimator, Output, ImuOutput
    est = Estimator(options, calibration)      # calibration: adf_vio.io.types.Calibration
    est.feed_imu(ImuSample) -> ImuOutput | None        # IMU-rate propagated pose
    est.feed_stereo(StereoFrame) -> Output | None      # filtered state after the frame
    est.feed_features(stamp_ns, features) -> Output | None   # already tracked frame
    est.reset(reason)
    from adf_vio.run.runner import run_dataset, run_stream, RunResult   # one code path
"""
