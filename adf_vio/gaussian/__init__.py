"""Model-agnostic Gaussian (assumed density) filtering: cubature rule, moment matching, EKF."""
