"""Errors the pipeline raises for problems with its input: each message names the problem and the fix."""


class ScanInputError(ValueError):
    """The scan (or an option describing it) cannot be processed as given."""


class ModelNotInstalledError(RuntimeError):
    """No trained model is available: the pipeline never falls back to random weights."""
