"""scoop_description: the work cell's geometry and the UR5e's kinematic model (see loader)."""

from scoop_description.loader import (
    CELL,
    UR5E,
    CellDescription,
    DescriptionError,
    UR5eDescription,
    config_path,
    load_cell,
    load_ur5e,
)

__all__ = [
    "CELL",
    "UR5E",
    "CellDescription",
    "DescriptionError",
    "UR5eDescription",
    "config_path",
    "load_cell",
    "load_ur5e",
]
