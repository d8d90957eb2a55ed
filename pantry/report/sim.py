"""REPORT.md's simulation section (profile=sim): the loop with camera, perception and arm.

Drawn from the rollouts under OUT/sim/ (pantry.reproduce.sim): per object count,
policy and condition (truth / noise-free camera / noisy camera) the success rate
judged on the settled simulator, with its episode count, the robot's own verdict
beside it (false successes and false failures), the failures by reason and the scenes skipped as
physically unstable; the pose error of perception; the seconds per step of
render, perception, planning and arm. No OUT/sim: no section.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow.parquet as pq

from pantry import keys
from pantry.config import model_facts
from pantry.dataset.reader import read_info
from pantry.errors import PantryError
from pantry.outputs import read_manifest
from pantry.paths import resolve_recorded
from pantry.report.markdown import percent, table

CONDITION_ORDER = ("truth", "camera", "camera_noisy")
TIMING_FILE = "sim_timing.json"
GOAL_KEYS = ("goal_tol", "goal_tilt_tol", "goal_yaw_tol")  # the simulator's verdict's tolerances


def _millimetres(value: float | None) -> str:
    return "–" if value is None else f"{1000 * value:.1f}"


def _degrees(value: float | None) -> str:
    return "–" if value is None else f"{math.degrees(value):.2f}"


def _failed_moves(episode: dict) -> int:
    """The failed moves of an episode: each one recorded (recovery), else the one that ended it."""
    if episode.get(keys.SIM_MOVE_FAILURES) is not None:
        return len([m for m in episode[keys.SIM_MOVE_FAILURES].split("; ") if m])
    return int(episode["reason"] == keys.OUTCOME_MOVE_FAILED)


def _rows(root: Path) -> list[dict]:
    rows = []
    for metrics_path in sorted((root / "sim").glob("*/" + keys.METRICS_JSON)):
        folder = metrics_path.parent
        manifest = read_manifest(folder)
        config = (manifest.config if manifest else None) or {}
        metrics = json.loads(metrics_path.read_text())
        camera = (config.get("sim") or {}).get("camera") or {}
        noisy = bool(camera.get("depth_noise") or camera.get("dropout"))
        condition = (
            "truth" if config.get("perception") == "truth" else ("camera_noisy" if noisy else "camera")
        )
        timing_path = folder / TIMING_FILE
        episodes = pq.read_table(folder / keys.EPISODES_FILE).to_pylist()
        rows.append(
            {
                "n": config.get("n_objects"),
                "policy": (config.get("policy") or {}).get("name"),
                "run": config.get("run") or "",
                "condition": condition,
                "noise": f"{camera.get('depth_noise', 0)} / {camera.get('dropout', 0)}",
                "tolerance": tuple((config.get("sim") or {}).get(k) for k in GOAL_KEYS),
                "episodes": len(episodes),
                "solved": sum(bool(e["success"]) for e in episodes),
                "moves": sum(int(e["steps"]) for e in episodes),  # attempted, the failed one included
                "failed_moves": sum(_failed_moves(e) for e in episodes),
                # the robot's own verdict (older rollouts, judged on the belief, lack the column)
                "believed": sum(bool(e.get(keys.SIM_BELIEF_SOLVED)) for e in episodes)
                if episodes and keys.SIM_BELIEF_SOLVED in episodes[0]
                else None,
                "metrics": metrics,
                "timing": json.loads(timing_path.read_text()) if timing_path.is_file() else None,
            }
        )
    order = {c: k for k, c in enumerate(CONDITION_ORDER)}
    return sorted(rows, key=lambda r: (r["n"], r["policy"], order.get(r["condition"], 9)))


def _model_lines(root: Path, rows: list[dict]) -> list[str]:
    """What the model policies plan with: the run's model, training data and label accuracy."""
    runs = sorted({r["run"] for r in rows if r["run"]})
    lines = []
    for run in runs:
        folder = root / "train" / Path(run).name  # OUT/train/<model>_s<seed>, wherever OUT was
        manifest = read_manifest(folder) if folder.is_dir() else None
        config = (manifest.config if manifest else None) or {}
        model = (config.get("model") or {}).get("name", "?")
        counts, states, world = [], 0, {}
        for data in config.get("data") or []:
            try:
                generator = read_info(resolve_recorded(data, folder)).get("config") or {}
            except (OSError, PantryError):
                continue  # moved or deleted since: the line says what is known
            counts.append(generator.get("n_objects"))
            states += int(generator.get("n_graphs") or 0)
            world = generator.get("world") or world
        evaluation = folder / "eval" / keys.EVALUATION_FILE
        scored = pq.read_table(evaluation).to_pylist() if evaluation.is_file() else []
        accuracy = ", ".join(
            f"n = {e['n_objects']}: {percent(e['accuracy'])}" for e in scored if e.get("applicable", True)
        )
        trained = (
            f"{states} states of {len(counts)} object counts ({min(counts)}..{max(counts)})"
            if counts
            else "?"
        )
        clearance = (config.get("model") or {}).get("clearance")
        try:
            sees = f", {model_facts(model).sees}"  # what the network is handed
        except PantryError:
            sees = ""
        lines.append(
            f"The model policies plan with `{model}` ({Path(run).name}{sees}, computed on the robot's "
            f"belief), trained on {trained} "
            f"of a world with gripper clearance {world.get('gripper_clearance', '?')} m "
            f"(the model's: {clearance} m); its label accuracy on fresh states: {accuracy or '–'}."
        )
    return [*lines, ""] if lines else []


def _tolerance_lines(rows: list[dict]) -> list[str]:
    """The goal tolerances the rows were judged with (older rollouts, judged on the belief, have none)."""
    judged = sorted({r["tolerance"] for r in rows if None not in r["tolerance"]})
    lines = [
        f"Judged at {1000 * pos:g} mm from the goal pose, {tilt:g} rad of tilt, {yaw:g} rad of yaw."
        for pos, tilt, yaw in judged
    ]
    if len(judged) < len(rows) and any(None in r["tolerance"] for r in rows):
        lines.append("Some rows come from rollouts judged on the robot's belief (no goal tolerance).")
    return [*lines, ""] if lines else []


def sim_section(root: Path) -> list[str]:
    rows = _rows(root)
    if not rows:
        return []
    success, errors, costs = [], [], []
    for r in rows:
        sim = r["metrics"].get(keys.METRICS_SIM) or {}
        failures = ", ".join(f"{k} {v}" for k, v in (sim.get("failures") or {}).items() if v) or "none"
        rate = r["solved"] / r["episodes"] if r["episodes"] else None
        head = [r["n"], r["policy"], r["condition"]]
        success.append(
            [
                *head,
                f"{percent(rate)} ({r['solved']} of {r['episodes']})",
                f"{r['moves'] - r['failed_moves']} of {r['moves']}",
                failures,
                f"{sim['retries']} ({sim['recovered']})" if "retries" in sim else "–",
                "–" if r["believed"] is None else r["believed"],
                sim.get("false_successes", "–"),
                sim.get("false_failures", "–"),
                sim.get("scenes_unstable"),
            ]
        )
        pose = sim.get("pose_error") or {}
        if r["condition"] != "truth":
            errors.append(
                [
                    *head,
                    r["noise"],
                    *(_millimetres(pose.get(q)) for q in ("p50", "p90", "p99", "max")),
                    _degrees((sim.get("yaw_error") or {}).get("p50")),
                    sim.get("missed_detections"),
                ]
            )
        t = r["timing"]
        if t:
            parts = [
                f"{t.get(k, 0.0):.3f}" for k in ("render_s", "perception_s", "planning_s", "arm_s", "step_s")
            ]
            cpu = t.get("cpu_step_s")  # older timing files lack it
            costs.append([*head, t.get("steps"), *parts, "–" if cpu is None else f"{cpu:.3f}"])
    lines = [
        "## Simulation: camera, perception, planner and arm (profile=sim)",
        "",
        "The paper's section 3.2 loop in PyBullet (docs/sim.md): per step a depth camera renders the "
        "table, perception estimates the poses, the policy chooses a move on that belief, the "
        "rail-mounted Panda picks and places it, physics settles, and the next step starts from what "
        "the simulator shows. `truth` feeds the simulator's poses; `camera` the noise-free depth "
        "camera's estimate; `camera_noisy` adds depth noise and dropout. `solved` is the settled "
        "simulator's verdict: every body within the stated goal tolerance of its goal pose "
        "(`sim.goal_tol`, `goal_tilt_tol`, `goal_yaw_tol`; pantry.sim.goal); `believed solved` is the "
        "robot's own, on its belief; a false success is an episode the robot believed solved and "
        "the simulator did not. Every row uses the arm "
        "(on 0.30 m finger rods, a stated hardware choice), `world=sim` with the simulator's "
        "stacking rules (no overhang) and the same scenes.",
        "",
        "What each row is handed: `camera` and `camera_noisy` rows start with no copy of the true "
        "poses; per step the robot gets the renderer's depth and colour frames and its instance "
        "masks (standing in for a learned segmenter: they group pixels, never name an object), the "
        "catalog's sizes and the goals, and plans on its belief from those; `truth` rows plan on "
        "the simulator's poses. Success, false successes and failures and the pose error are "
        "against the settled simulator's truth, never the belief.",
        "",
        *_tolerance_lines(rows),
        *_model_lines(root, rows),
        "### Success and why episodes fail",
        "",
        *table(
            [
                "objects",
                "policy",
                "perception",
                "solved",
                "moves done",
                "failures by reason",
                "retries (episodes recovered)",
                "believed solved",
                "false successes",
                "false failures",
                "unstable scenes skipped",
            ],
            success,
        ),
    ]
    if errors:
        lines += [
            "### Pose error of perception (mm, every seen object at every step)",
            "",
            *table(
                [
                    "objects",
                    "policy",
                    "perception",
                    "noise / dropout",
                    "p50",
                    "p90",
                    "p99",
                    "max",
                    "yaw p50 (deg)",
                    "missed",
                ],
                errors,
            ),
        ]
    if costs:
        lines += [
            "### Seconds per step",
            "",
            "Mean wall time per step on the machine that ran it (render, perception, the policy's "
            "planning, the arm's planning and motion with the settling physics; under other jobs' "
            "load it grows), and the process's CPU seconds per step, look to end of move (the "
            "step's own cost).",
            "",
            *table(
                [
                    "objects",
                    "policy",
                    "perception",
                    "steps",
                    "render",
                    "perception",
                    "planning",
                    "arm",
                    "step",
                    "CPU / step",
                ],
                costs,
            ),
        ]
    return lines
