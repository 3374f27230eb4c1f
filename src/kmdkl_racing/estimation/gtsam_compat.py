"""The fixed-lag smoother across the GTSAM versions the project runs on.

GTSAM 4.3 (the development machine's wheel) has `IncrementalFixedLagSmoother` in `gtsam` with
`calculateEstimateVector(key)` and `marginalCovariance(key)`. GTSAM 4.2 (the cars' source build,
requirements-car.txt) has it in `gtsam_unstable` without those two: there the estimate comes
from the window's values and the covariance from its iSAM2 (a copy: about 20 us for the
estimator's 0.5 s window), as 4.3 computes them. Anything older, or a 4.2 built without its
unstable Python module, is refused at import with what to build.
"""
import gtsam

if hasattr(gtsam, "IncrementalFixedLagSmoother"):
    IncrementalFixedLagSmoother = gtsam.IncrementalFixedLagSmoother
    KeyTimestampMap = gtsam.FixedLagSmootherKeyTimestampMap
else:
    try:
        import gtsam_unstable
    except ImportError as error:
        raise ImportError(
            "this gtsam has no IncrementalFixedLagSmoother and there is no gtsam_unstable (%s): the estimator "
            "needs gtsam >= 4.3, or gtsam 4.2 built with -DGTSAM_BUILD_UNSTABLE=ON -DGTSAM_UNSTABLE_BUILD_PYTHON=ON "
            "(docs/operations/installing.md)" % error) from error
    IncrementalFixedLagSmoother = gtsam_unstable.IncrementalFixedLagSmoother
    KeyTimestampMap = gtsam_unstable.FixedLagSmootherKeyTimestampMap

_DIRECT = hasattr(IncrementalFixedLagSmoother, "calculateEstimateVector")


def estimate_vector(smoother, key):
    """The smoothed vector value of `key`."""
    if _DIRECT:
        return smoother.calculateEstimateVector(key)
    return smoother.calculateEstimate().atVector(key)


def marginal_covariance(smoother, key):
    """The marginal covariance of `key` in the smoother's window."""
    if _DIRECT:
        return smoother.marginalCovariance(key)
    return smoother.getISAM2().marginalCovariance(key)
