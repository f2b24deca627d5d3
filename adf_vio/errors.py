"""The project's root exception.

Every expected failure (bad file, bad config, bad input) raises a subclass of
:class:`AdfVioError` with a one-line message naming the file or topic and the problem.
The CLI maps these to one log line and exit code 1; core code never calls ``sys.exit``.
"""


class AdfVioError(Exception):
    """Root of every expected adf_vio failure."""


class ConfigError(AdfVioError):
    """A configuration file or option is invalid."""


class DataError(AdfVioError):
    """A dataset, bag, calibration or trajectory file is missing or malformed."""


class NumericalError(AdfVioError):
    """A numerical operation failed (e.g. a covariance that is not positive definite)."""
