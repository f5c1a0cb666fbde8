"""The one error of calibration: input that cannot give a calibration (the CLI exits with 2)."""

__all__ = ["CalibrationError"]


class CalibrationError(ValueError):
    """A calibration that cannot be made from the data given; the message says what to fix."""
