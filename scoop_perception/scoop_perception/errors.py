"""The one exception family of scoop_perception.

Every error raised by the pure cores derives from :class:`PerceptionError`; its message
says what was wrong and, where there is a fixed set, lists the valid options. Nodes map
the subclasses to the error codes of their service responses.
"""

from __future__ import annotations


class PerceptionError(Exception):
    """Base of every error raised by scoop_perception's pure modules."""


class InvalidInputError(PerceptionError):
    """Arrays of the wrong shape, dtype, length or with NaN where numbers are required."""


class InvalidImageError(PerceptionError):
    """An image with an unsupported encoding, mismatched size, or bad intrinsics."""


class InvalidDepthError(PerceptionError):
    """A depth image with too little valid data (0 or NaN) for the requested operation."""


class OutsideError(PerceptionError):
    """A point outside the tray, outside the image, or behind the camera."""


class UnknownObservationError(PerceptionError):
    """An observation id that is not held (never captured, or evicted from the history)."""


class TransformUnavailableError(PerceptionError):
    """The camera's pose is to come from /tf, and the tray -> camera transform is not there."""
