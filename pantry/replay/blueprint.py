"""The Rerun layouts: a replay (scene, probabilities, errors, moves) and a sweep's training curves."""

from __future__ import annotations

import rerun.blueprint as rrb

from pantry import keys


def replay_blueprint(sim: bool = False) -> rrb.Blueprint:
    """The 3-D scene on the left; on the right the selected step's class probabilities (the
    moved object's and the expert's), the errors per step of each episode, and the move log.
    With `sim` (a simulated rollout) the camera's colour, depth and segmentation sit under the scene.
    Scrub on `tick`."""
    scene = rrb.Spatial3DView(name="scene", origin=keys.ENTITY_WORLD)
    if sim:
        scene = rrb.Vertical(
            scene,
            rrb.Horizontal(
                rrb.Spatial2DView(
                    name="rgb", origin=keys.ENTITY_CAMERA, contents=[f"{keys.ENTITY_CAMERA_RGB}"]
                ),
                rrb.Spatial2DView(
                    name="depth", origin=keys.ENTITY_CAMERA, contents=[f"{keys.ENTITY_CAMERA_DEPTH}"]
                ),
                rrb.Spatial2DView(
                    name="segmentation",
                    origin=keys.ENTITY_CAMERA,
                    contents=[f"{keys.ENTITY_CAMERA_SEGMENTATION}"],
                ),
            ),
            row_shares=[2, 1],
        )
    return rrb.Blueprint(
        rrb.Horizontal(
            scene,
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.BarChartView(name="p(class) of the moved object", origin=keys.ENTITY_PROBS_CHOSEN),
                    rrb.BarChartView(name="p(class) of the expert's object", origin=keys.ENTITY_PROBS_EXPERT),
                ),
                rrb.TimeSeriesView(name="wrong labels per step", origin=keys.ENTITY_ERRORS),
                rrb.TextLogView(name="moves", origin=keys.ENTITY_LOG),
                row_shares=[1, 1, 1],
            ),
            column_shares=[3, 2],
        ),
        # The global counter: every episode one after another on one time axis.
        rrb.TimePanel(timeline=keys.TIMELINE_TICK),
        collapse_panels=False,
    )


def training_blueprint(runs: list[str]) -> rrb.Blueprint:
    """A sweep's training metrics: per split one plot of every run's accuracy, and the
    training loss, on `epoch`. `runs`: the runs' entity paths (`training/<run>`)."""

    def plot(name: str, split: str, metric: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            name=name, origin=keys.ENTITY_TRAINING, contents=[f"/{r}/{split}/{metric}" for r in runs]
        )

    return rrb.Blueprint(
        rrb.Vertical(
            *(plot(f"{split} accuracy", split, keys.ACCURACY) for split in keys.SPLIT_NAMES),
            plot("train loss", "train", keys.LOSS),
        ),
        rrb.TimePanel(timeline=keys.TIMELINE_EPOCH),
        collapse_panels=False,
    )
