"""vo-eval: planar 1-point RGB-D visual odometry (Fabian & Clayton 2014) and its error analysis."""

from vo_eval.errors import ConfigError, EvaluationError, InputError, ReportError, VoEvalError

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "EvaluationError",
    "InputError",
    "ReportError",
    "VoEvalError",
    "__version__",
]
