"""Running the estimator over a stream: the run loop, its pipelines, threads and processes.

The model (:mod:`adf_vio.vio`) is single-threaded and fed one item at a time; this package
decides how items reach it when a whole source is run offline:

- :mod:`~adf_vio.run.runner`: :func:`~adf_vio.run.runner.run_dataset` /
  :func:`~adf_vio.run.runner.run_stream` -> :class:`~adf_vio.run.runner.RunResult` (the
  offline run of ``adf-vio run``, the bench and the studies);
- :mod:`~adf_vio.run.pipeline` and :mod:`~adf_vio.run.process_pipeline`: tracking in a
  thread or in a second process ahead of the filter;
- :mod:`~adf_vio.run.track_worker`: the front end's side of those pipelines;
- :mod:`~adf_vio.run.ahead`: equalising stereo frames ahead of the tracking;
- :mod:`~adf_vio.threads`: OpenCV's and the BLAS pools' thread settings;
- :mod:`~adf_vio.run.fresh`: one ``adf-vio run`` in a fresh process (speed and sensitivity).

vio_node does not use the run loop: it calls the Estimator's ``feed_imu`` / ``feed_stereo``
from its own estimator thread (:mod:`adf_vio.ros.node`).
"""
