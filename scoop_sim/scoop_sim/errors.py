"""The one exception family of scoop_sim: every error names what was wrong and the valid options."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error raised by the simulator's pure core."""


class UnknownMaterialError(SimError, KeyError):
    """A material name that is not in the material table."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class UnknownCompositionError(SimError, ValueError):
    """A composition that is not one of single, mixture, partition, layers."""


class InvalidSpecError(SimError, ValueError):
    """A terrain spec that does not parse, has unknown keys or inconsistent values."""


class InvalidActionError(SimError, ValueError):
    """A scoop action or target pose that is NaN, outside its range or outside the workspace."""


class UnreachableError(SimError, RuntimeError):
    """The arm cannot reach the requested tool pose (inverse kinematics did not converge)."""


class InvalidSoilParamsError(SimError, ValueError):
    """A soil model constant that is unknown, of the wrong type or not one of its valid values."""
