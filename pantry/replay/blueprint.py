"""The Rerun layout of a replay: the 3D scene, the move log, the class probabilities."""

from __future__ import annotations

import rerun.blueprint as rrb

from pantry import keys


def replay_blueprint() -> rrb.Blueprint:
    """Scene on the left; moves and probabilities stacked on the right; scrub on `tick`."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene", origin=keys.ENTITY_WORLD),
            rrb.Vertical(
                rrb.TextLogView(name="moves", origin=keys.ENTITY_LOG),
                rrb.TimeSeriesView(name="class probabilities", origin=keys.ENTITY_PROBS),
                row_shares=[1, 1],
            ),
            column_shares=[3, 2],
        ),
        # The global counter: every episode one after another on one time axis.
        rrb.TimePanel(timeline=keys.TIMELINE_TICK),
        collapse_panels=False,
    )
