"""The paper's reported figures, in one place, so REPORT.md can set ours beside them.

Sources: section 4.2 (test accuracy, figure 6) and sections 4.3-4.4 (zero-shot
accuracy per object count, figure 5) of the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

# Within this many points of an "about X %" claim counts as agreeing with it.
APPROX_TOLERANCE = 0.05
PAPER_SEEDS = 10  # figure 6: "min, mean, and max of 10 seeds"
PAPER_TRAIN_N_OBJECTS = 5  # both networks were trained on 5-object scenes


@dataclass(frozen=True)
class Claim:
    """One number the paper states: `relation` is '>' (over) or '≈' (about)."""

    relation: str
    value: float

    @property
    def text(self) -> str:
        return f"{self.relation} {100 * self.value:.0f} %"

    def agrees(self, ours: float) -> bool:
        if self.relation == ">":
            return ours > self.value
        return abs(ours - self.value) <= APPROX_TOLERANCE


# Section 4.2: final test accuracy per model.
TEST_ACCURACY = {
    "gnn": Claim(">", 0.95),
    "mlp": Claim("≈", 0.80),
    "baseline": Claim("≈", 0.62),
}

# Sections 4.3-4.4: the GNN trained on 5 objects, scored on 1000 fresh states per count.
ZERO_SHOT_CLAIM = Claim(">", 0.85)
ZERO_SHOT_RANGE = range(6, 16)  # "over 85 % even for the number of objects from 6 to 15"


def zero_shot_note(n_objects: int) -> str:
    """What the paper says about the GNN's accuracy at `n_objects` (empty if nothing)."""
    if n_objects in ZERO_SHOT_RANGE:
        return ZERO_SHOT_CLAIM.text
    if n_objects == 1:
        return "guessing level"
    if n_objects < PAPER_TRAIN_N_OBJECTS:
        return "much worse than at 5"
    if n_objects == PAPER_TRAIN_N_OBJECTS:
        return f"{TEST_ACCURACY['gnn'].text} (trained count)"
    return ""
