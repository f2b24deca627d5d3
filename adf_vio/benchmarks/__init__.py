"""Speed benchmarks (no accuracy asserted; their output is quoted in docs/SPEED.md).

- :mod:`~adf_vio.benchmarks.speed`: the real-time factor of ``adf-vio run`` per source and
  configuration, against a baseline checkout (``python -m adf_vio.benchmarks.speed``);
- :mod:`~adf_vio.benchmarks.pacing`: the estimator's cost a frame when paced at real time;
- :mod:`~adf_vio.benchmarks.frontend_bench`: the front end alone.
"""
