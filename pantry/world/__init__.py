"""pantry.world: boxes on a table, their legal moves and the transition function."""

from pantry.world.sampling import sample_configuration, sample_scene, table_from_config
from pantry.world.scene import Scene, Table
from pantry.world.transition import (
    IllegalMoveError,
    apply_move,
    configuration_violation,
    move_violation,
)

__all__ = [
    "IllegalMoveError",
    "Scene",
    "Table",
    "apply_move",
    "configuration_violation",
    "move_violation",
    "sample_configuration",
    "sample_scene",
    "table_from_config",
]
