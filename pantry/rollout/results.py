"""One episode's result: a row of episodes.parquet and what the metrics sum over.

Its own module so that the runner, which makes them, and the outputs and simulator metrics,
which read them, import it from below rather than from each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pybullet loads only for a simulated rollout
    from pantry.sim.loop import SimStats


@dataclass
class EpisodeResult:
    """One row of episodes.parquet, and what the metrics sum over."""

    episode: int
    scene: int  # the scene index k it was drawn with
    success: bool
    steps: int  # moves made, the refused one included
    expert_steps: int  # len(solve(scene))
    illegal_moves: int
    reason: str  # keys.OUTCOME_REASONS
    nodes_scored: int = 0  # objects whose model prediction was compared with the expert's label
    nodes_agreed: int = 0
    sim: SimStats | None = None  # perception=camera / executor=arm only
