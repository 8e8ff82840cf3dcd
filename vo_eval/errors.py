"""The exception hierarchy: one root, a subclass per layer.

Every message is built before raising and quotes the offending file, topic,
key or value, so the CLI can print it as a single line.
"""


class VoEvalError(Exception):
    """Root of every error vo-eval raises on purpose."""


class ConfigError(VoEvalError):
    """An invalid configuration file, key or value."""


class InputError(VoEvalError):
    """A log, dataset folder, image or ground-truth file that cannot be used."""


class EvaluationError(VoEvalError):
    """An evaluation that cannot produce an honest number (e.g. no overlap with ground truth)."""


class ReportError(VoEvalError):
    """A results folder, baseline or tolerance file that cannot be read or written."""
