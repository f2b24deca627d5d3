"""Model-agnostic Gaussian (assumed density) filtering: cubature rule, moment matching, EKF.

METHOD.md §2. Model functions are vectorised over rows (a batch of points (N, n) -> (N, k));
Jacobians are single-point; predictions return ``(m_pred, P_pred)``, updates a
:class:`GaussianUpdate`. Nothing is inverted, every returned covariance is symmetric, and a
covariance that is not positive definite raises :class:`~adf_vio.errors.NumericalError`
after the small documented diagonal boost (:data:`JITTERS`).
"""

from adf_vio.gaussian.cubature import BatchFn, cubature_rule, moment_match, sigma_points
from adf_vio.gaussian.filters import (
    GaussianUpdate,
    Index,
    JacFn,
    NoiseFn,
    NoiseJacFn,
    ekf_predict,
    ekf_predict_additive,
    ekf_predict_block,
    ekf_update,
    ekf_update_block,
    ukf_predict,
    ukf_predict_additive,
    ukf_predict_block,
    ukf_update,
    ukf_update_block,
)
from adf_vio.gaussian.jacobian import check_jacobian, numerical_jacobian
from adf_vio.gaussian.linalg import (
    JITTERS,
    chi2_gate,
    chi2_threshold,
    cho_solve,
    cholesky_psd,
    psd_solve,
    symmetrize,
)

__all__ = [
    'JITTERS',
    'BatchFn',
    'GaussianUpdate',
    'Index',
    'JacFn',
    'NoiseFn',
    'NoiseJacFn',
    'check_jacobian',
    'chi2_gate',
    'chi2_threshold',
    'cho_solve',
    'cholesky_psd',
    'cubature_rule',
    'ekf_predict',
    'ekf_predict_additive',
    'ekf_predict_block',
    'ekf_update',
    'ekf_update_block',
    'moment_match',
    'numerical_jacobian',
    'psd_solve',
    'sigma_points',
    'symmetrize',
    'ukf_predict',
    'ukf_predict_additive',
    'ukf_predict_block',
    'ukf_update',
    'ukf_update_block',
]
