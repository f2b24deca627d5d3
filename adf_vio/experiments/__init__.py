"""Experiments: the bench (the paper's Table I), the stress study, robustness and sensitivity.

Each experiment runs the estimator (:mod:`adf_vio.run`) on generated or recorded sequences and
scores the results with :mod:`adf_vio.eval`:

- :mod:`~adf_vio.experiments.sequences`: the bench's synthetic and semi-real sequences;
- :mod:`~adf_vio.experiments.bench`: every configuration on every sequence, the table, plots;
- :mod:`~adf_vio.experiments.robustness` and :mod:`~adf_vio.experiments.corrupt`: the
  corruption sweeps (IMU noise, track swaps);
- :mod:`~adf_vio.experiments.study` and :mod:`~adf_vio.experiments.simrun`: the stress study
  on simulator projections (no images) and its rendered confirmation;
- :mod:`~adf_vio.experiments.sensitivity`: the spread of one configuration under tiny
  perturbations (``python -m adf_vio.experiments.sensitivity``).
"""
