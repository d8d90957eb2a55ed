"""What a simulated rollout adds to episodes.parquet and metrics.json, and its timing file.

Only for perception=camera or executor=arm: a plain rollout's files keep their
exact bytes. Wall-clock timings go to OUT/sim_timing.json, not metrics.json, so
that the metrics stay the same bytes for the same config and seed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np
import pyarrow as pa

from pantry import keys

if TYPE_CHECKING:  # loop imports pybullet; these functions only read what it made
    from pantry.sim.loop import SimStats


class EpisodeResult(Protocol):
    """What these metrics read of an episode's result (pantry.rollout.results.EpisodeResult,
    which the rollout above makes: named here by its fields, so that nothing imports upward)."""

    success: bool  # the settled simulator's verdict
    reason: str
    sim: SimStats


TIMING_FILE = "sim_timing.json"
GOAL_QUANTILES = (("p50", 0.5), ("p99", 0.99), ("max", 1.0))  # of every object's final distance to its goal


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def episode_columns(results: list[EpisodeResult]) -> list[tuple[str, pa.DataType, list]]:
    """(name, type, values) of the columns a simulated rollout appends to episodes.parquet."""
    stats = [r.sim for r in results]
    return [
        (keys.SIM_FAILURE, pa.string(), [s.failure for s in stats]),
        (keys.SIM_RETRIES, pa.int32(), [s.retries for s in stats]),
        (keys.SIM_MOVE_FAILURES, pa.string(), ["; ".join(s.move_failures) for s in stats]),
        (keys.SIM_POSE_ERROR_MEDIAN, pa.float64(), [_median(s.pose_errors) for s in stats]),
        (keys.SIM_YAW_ERROR_MEDIAN, pa.float64(), [_median(s.yaw_errors) for s in stats]),
        (keys.SIM_MISSED, pa.int32(), [s.missed for s in stats]),
        (keys.SIM_DRIFT, pa.float64(), [s.drift for s in stats]),
        (keys.SIM_PATH_LENGTH, pa.float64(), [s.path_length for s in stats]),
        (keys.SIM_ARM_DURATION, pa.float64(), [s.duration for s in stats]),
        (keys.SIM_BELIEF_SOLVED, pa.bool_(), [s.belief_solved for s in stats]),
        (keys.SIM_AT_GOAL, pa.int32(), [int(s.verdict.at_goal.sum()) for s in stats]),
        (keys.SIM_GOAL_ERROR_MAX, pa.float64(), [float(s.verdict.error.max()) for s in stats]),
        (keys.SIM_TILT_MAX, pa.float64(), [float(s.verdict.tilt.max()) for s in stats]),
    ]


def _quantiles(values: np.ndarray) -> dict:
    """p50, p90, p99 and max of `values` (empty: none)."""
    if not len(values):
        return {}
    out = {f"p{int(q * 100)}": float(np.quantile(values, q)) for q in (0.5, 0.9, 0.99)}
    return out | {"max": float(values.max())}


def failure_kind(reason: str) -> str:
    """ "disturbed 3" -> "disturbed": the reason without the object it names."""
    return reason.split(" ")[0]


def sim_metrics(results: list[EpisodeResult], unstable: int | None) -> dict:
    """metrics.json's `sim` block: the verdicts, failures by reason, pose error, drift, misses."""
    stats = [r.sim for r in results]
    errors = np.array([e for s in stats for e in s.pose_errors])
    failures = {reason: 0 for reason in keys.SIM_FAILURES}
    move_failures = dict(failures)
    for s in stats:
        if s.failure:
            failures[failure_kind(s.failure)] += 1
        for reason in s.move_failures:
            move_failures[failure_kind(reason)] += 1
    quantiles = _quantiles(errors)
    yaw = _quantiles(np.array([e for s in stats for e in s.yaw_errors]))
    solved = [r.success for r in results]  # the simulator's verdict
    believed = [s.belief_solved for s in stats]
    goal_errors = np.concatenate([s.verdict.error for s in stats])
    return {
        # Success is judged on the settled simulator (pantry.sim.goal); the robot's own verdict
        # beside it: believed solved but not (false successes), or solved unbeknown (false failures).
        "belief_success_rate": float(np.mean(believed)),
        "false_successes": sum(b and not t for b, t in zip(believed, solved)),
        "false_failures": sum(t and not b for b, t in zip(believed, solved)),
        "objects_at_goal": float(np.mean(np.concatenate([s.verdict.at_goal for s in stats]))),
        "goal_error": {q: float(np.quantile(goal_errors, v)) for q, v in GOAL_QUANTILES},
        "outcomes": {reason: sum(r.reason == reason for r in results) for reason in keys.SIM_OUTCOME_REASONS},
        "failures": failures,  # episodes by the failed move that ended them
        # Recovery: every failed move by reason (those retried included), the retries made, and
        # the episodes solved (on the simulator) after at least one failed move.
        "move_failures": move_failures,
        "retries": int(sum(s.retries for s in stats)),
        "recovered": sum(bool(r.success and r.sim.retries) for r in results),
        "sim_time_mean": float(np.mean([s.sim_time for s in stats])),  # simulated seconds per episode
        "pose_error": quantiles or None,  # metres over every seen object of every step
        "yaw_error": yaw or None,  # radians over every seen object of every step
        "missed_detections": int(sum(s.missed for s in stats)),
        "max_drift": float(max(s.drift for s in stats)),
        "mean_path_length": float(np.mean([s.path_length for s in stats])),
        "scenes_unstable": unstable,  # skipped: their start or goal would fall over
    }


def timing(results: list[EpisodeResult]) -> dict:
    """Mean wall seconds per step of render, perception, planning and arm, and CPU seconds (sim_timing.json)."""
    costs = [c for r in results for c in r.sim.cost]
    parts = ("render", "perception", "planning", "arm")
    means = {f"{p}_s": float(np.mean([getattr(c, p) for c in costs])) if costs else 0.0 for p in parts}
    means["step_s"] = sum(means.values())
    means["cpu_step_s"] = float(np.mean([c.cpu for c in costs])) if costs else 0.0  # process CPU, not wall
    means["steps"] = len(costs)
    return means
