"""The closed loop in the simulator: camera -> perception -> policy -> arm -> settled world."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.rollout.outputs import EPISODES_SCHEMA
from pantry.rollout.runner import rollout
from pantry.sim.loop_metrics import TIMING_FILE


def run(tmp_path, name: str, *overrides: str) -> tuple[dict, list[dict]]:
    out = tmp_path / name
    cfg = to_schema(compose_config("rollout", [f"out={out}", "progress=false", "log=false", *overrides]))
    rollout(cfg)
    metrics = json.loads((out / keys.METRICS_JSON).read_text())
    return metrics, pq.read_table(out / keys.EPISODES_FILE).to_pylist()


def test_camera_loop_accounts_for_every_episode(tmp_path):
    metrics, rows = run(
        tmp_path, "camera", "perception=camera", "executor=teleport", "n_objects=4", "episodes=3"
    )
    sim = metrics[keys.METRICS_SIM]
    failed = [row for row in rows if row["reason"] == keys.OUTCOME_MOVE_FAILED]
    assert sum(sim["failures"].values()) == len(failed)
    assert metrics["success_rate"] == sum(row["success"] for row in rows) / len(rows)
    assert sim["pose_error"]["p50"] <= 5e-3  # noise-free depth
    timing = json.loads((tmp_path / "camera" / TIMING_FILE).read_text())
    # every step renders and perceives: it costs the process CPU time
    assert timing["steps"] >= len(rows) and timing["cpu_step_s"] > 0


def test_arm_failures_end_the_episode_and_are_counted_by_reason(tmp_path):
    metrics, rows = run(tmp_path, "arm", "perception=camera", "executor=arm", "n_objects=3", "episodes=2")
    sim = metrics[keys.METRICS_SIM]
    failed = [row for row in rows if row["reason"] == keys.OUTCOME_MOVE_FAILED]
    assert sum(sim["failures"].values()) == len(failed)
    for row in failed:
        assert row[keys.SIM_FAILURE].split(" ")[0] in keys.SIM_FAILURES
    for row in rows:
        assert row["success"] == (row["reason"] == "solved")
    assert sim["pose_error"]["p50"] <= 5e-3


def test_the_default_loop_writes_no_simulator_columns(tmp_path):
    metrics, rows = run(tmp_path, "plain", "n_objects=3", "episodes=2")
    assert keys.METRICS_SIM not in metrics
    assert list(rows[0]) == EPISODES_SCHEMA.names
    assert not (tmp_path / "plain" / TIMING_FILE).exists()


def test_the_expert_with_noise_free_perception_and_the_arm_solves_every_episode(tmp_path):
    # world=sim (the arm's gaps and two-level stacks): 5 episodes of 4 objects, camera + arm.
    # Episode 0: a pudding box's goal is 1.5 mm from the table's right edge, where the Franka
    # takes it only across its 35 mm side. Every grasp choice was refused there (`collision`,
    # the episode over) until the fallback planned the carried part of a move from the grasp
    # on, at every IK branch there; now its first try settles off the goal (`slipped`) and the
    # retry puts it there: every episode solved on the simulator, none believed otherwise.
    overrides = ["perception=camera", "executor=arm", "world=sim", "n_objects=4", "episodes=5"]
    metrics, rows = run(tmp_path, "solve", *overrides)
    assert [row["reason"] for row in rows] == ["solved"] * 5
    assert metrics["success_rate"] == 1.0
    sim = metrics[keys.METRICS_SIM]
    assert sum(sim["failures"].values()) == 0
    assert sim["pose_error"]["p50"] <= 5e-3
    assert sim["max_drift"] < 0.01  # the settled world stays where the planner put it
    assert all(row[keys.SIM_AT_GOAL] == 4 and row[keys.SIM_BELIEF_SOLVED] for row in rows)
    assert sim["false_successes"] == sim["false_failures"] == 0
    assert max(row[keys.SIM_GOAL_ERROR_MAX] for row in rows) <= 0.01
    assert sim["yaw_error"]["p50"] <= np.radians(2.0)  # read from each top face's outline
    assert all(row[keys.SIM_YAW_ERROR_MEDIAN] is not None for row in rows)


def test_simulated_rollouts_sample_stacks_inside_their_carrier():
    # sim.stack_within puts a sampled stack's whole top box on its carrier and sim.stack_inset
    # keeps it that much further in (on an axis with less room, centred), checked here from the poses alone;
    # the plain loop samples the world's own scenes.
    from pantry.rollout.runner import SceneStream
    from pantry.world import sample_scene

    overrides = ["executor=arm", "world=sim", "n_objects=15", "sim.stack_inset=0.01"]
    cfg = to_schema(compose_config("rollout", overrides))
    stacks = 0
    for _, (_k, scene, _, _) in zip(range(6), SceneStream(cfg)):
        for pos in (scene.pos, scene.goal):
            tops = pos[:, 2] + scene.sizes[:, 2]
            for j in np.flatnonzero(pos[:, 2] > 1e-6):
                offset = np.abs(pos[j, :2] - pos[:, :2])
                under = np.flatnonzero(
                    (np.abs(tops - pos[j, 2]) < 1e-6) & (offset <= scene.sizes[:, :2] / 2).all(1)
                )
                assert len(under) == 1
                c = under[0]
                room = (scene.sizes[c, :2] - scene.sizes[j, :2]) / 2 - offset[c]  # footprint to carrier edge
                assert np.all((room >= 0.01 - 1e-9) | (offset[c] < 1e-9))  # per axis: inset, or centred
                stacks += 1
    assert stacks > 10
    plain = to_schema(compose_config("rollout", ["world=sim", "n_objects=15"]))
    scene = next(iter(SceneStream(plain)))[1]
    assert np.array_equal(
        scene.pos, sample_scene(np.random.default_rng([plain.seed, 0]), 15, plain.world).pos
    )


def test_the_arm_parks_elsewhere_when_the_experts_intermediate_pose_is_flush_against_a_tall_box():
    # Two cracker boxes (60 x 158 mm, 210 mm tall; too deep to take across y): one stands at the
    # far left of the staging strip, and the expert's first intermediate pose for the other is
    # flush against it (x = 0.03 + 0.03 + 0.03 = 0.09), where a finger cannot go down between them.
    from pantry.expert import intermediate_pose
    from pantry.sim.loop import TIGHT, USUAL, SimWorld
    from pantry.world import Scene, Table, apply_move

    cfg = to_schema(compose_config("rollout", ["perception=truth", "executor=arm"]))
    cracker = [0.060, 0.158, 0.210]
    pos = np.array([[0.4, 0.3, 0.0], [0.03, 0.9 - 0.079, 0.0]])
    scene = Scene(["a", "b"], np.array([cracker, cracker]), pos, pos.copy(), Table())
    chosen = intermediate_pose(scene, 0, cfg.expert.intermediate, cfg.expert.grid_step)
    assert chosen[0] == pytest.approx(0.09) and chosen[1] == pytest.approx(0.819)
    world = SimWorld(cfg)
    try:
        world.reset(scene, [0, 0, 0])
        state = world.observe(scene)
        assert world.execute(0, chosen, 0.0) == keys.SIM_COLLISION  # as an expert's move: refused
        world.reset(scene, [0, 0, 0])
        state = world.observe(scene)
        searches = []  # the grasp searches of each move tried: another spot, usual grasps first
        move = world.arm.move
        world.arm.move = lambda *args: searches.append(args[3:]) or move(*args)
        assert world.execute(0, chosen, 0.0, parking=state) == ""  # as a parking move: elsewhere
        assert searches[0] == searches[-1] == (USUAL,) and (TIGHT,) not in searches
        placed = world.placed
        assert placed[0] >= 0.09 + 0.03 - 1e-9 and placed[1] >= scene.table.depth  # on the strip, apart
        apply_move(scene, 0, placed)  # a legal move of the world (raises otherwise)
        assert np.abs(world.sim.poses()[0] - placed).max() < cfg.sim.place_tol / 2  # put down by physics
        # the belief waits for the next look (a measurement); the command says only where to look first
        assert np.array_equal(world.prior[0], placed) and np.abs(world.belief[0] - pos[0]).max() < 1e-3
        world.observe(apply_move(state, 0, placed))
        assert np.array_equal(world.belief[0], world.sim.poses()[0])  # perception=truth measures exactly
    finally:
        world.close()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        # looking up and away: the table lies behind the camera
        (["sim.camera.target=[0.4,-2.0,3.0]"], "sim.camera sees no part of the table"),
        # pointed at the table, but it lies beyond the far plane
        (["sim.camera.far=0.5"], "sim.camera sees no part of the table"),
        (["sim.settle_steps=0"], "sim.settle_steps must be >= 1"),
    ],
)
def test_an_impossible_sim_config_gets_one_line_and_a_nonzero_exit(args, message, tmp_path):
    from tests import warm

    overrides = ["perception=camera", "executor=arm", "n_objects=3", "episodes=1", *args, f"out={tmp_path}/o"]
    result = warm.pantry("rollout", *overrides)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pantry rollout: error: ") and message in lines[0]
    assert not (tmp_path / "o").exists()
