"""The episode's verdict comes from the settled simulator, never from the robot's belief."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pybullet as p
import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.config import SimConfig
from pantry.rollout.runner import rollout
from pantry.sim.goal import judge_goal
from pantry.sim.loop import SimWorld
from pantry.sim.scene import SimScene
from pantry.world import Scene, Table

KNOCK = 0.12  # metres: the knock, a box pushed at least 12 cm off its goal


def _knock(world: SimWorld, j: int, goal: np.ndarray) -> float:
    """Push object j onto free table at least KNOCK from its goal (nothing else touched); the distance."""
    pos, sizes = world.sim.poses(), world.sim.sizes
    others = np.arange(len(pos)) != j
    for x in np.arange(0.05, 0.76, 0.01):
        for y in np.arange(0.05, 0.86, 0.01):
            spot = np.array([x, y, 0.0])
            gap = np.abs(pos[others, :2] - spot[:2]) - (sizes[others, :2] + sizes[j, :2]) / 2
            if np.linalg.norm(spot - goal[j]) >= KNOCK and (gap.max(axis=1) > 0.02).all():
                world.sim.set_pose(j, spot)
                world.sim.settle()
                return float(np.linalg.norm(spot - goal[j]))
    raise AssertionError("no free spot")


def _scene() -> Scene:
    sizes = np.array([[0.06, 0.158, 0.21], [0.085, 0.085, 0.033], [0.07, 0.05, 0.1]])
    pos = np.array([[0.2, 0.3, 0.0], [0.5, 0.3, 0.0], [0.5, 0.6, 0.0]])
    return Scene(["a", "b", "c"], sizes, pos, pos.copy(), Table())


def _turn(sim: SimScene, i: int, yaw: float = 0.0, roll: float = 0.0) -> None:
    """Object i turned about its own centre (yaw about z, roll about x), left where it stands."""
    body = sim.body_ids[i]
    centre, _ = p.getBasePositionAndOrientation(body, physicsClientId=sim.client)
    quat = p.getQuaternionFromEuler([roll, 0.0, yaw])
    p.resetBasePositionAndOrientation(body, centre, quat, physicsClientId=sim.client)


def test_the_verdict_holds_each_object_to_the_stated_tolerances():
    cfg = SimConfig()  # goal_tol 0.01 m, goal_tilt_tol 0.1 rad, goal_yaw_tol 0.1 rad
    scene = _scene()
    with SimScene(cfg) as sim:
        sim.load(scene)
        verdict = judge_goal(sim, scene.goal, cfg)
        assert verdict.solved and verdict.error.max() < 1e-9
        sim.set_pose(0, scene.goal[0] + [0.006, 0.006, 0.0])  # 8.5 mm: inside 1 cm
        sim.set_pose(1, scene.goal[1] + [0.0, 0.011, 0.0])  # 11 mm: outside
        verdict = judge_goal(sim, scene.goal, cfg)
        assert verdict.error == pytest.approx([np.hypot(0.006, 0.006), 0.011, 0.0], abs=1e-9)
        assert verdict.at_goal.tolist() == [True, False, True] and not verdict.solved
        sim.set_poses(scene.goal)
        _turn(sim, 0, yaw=np.pi)  # half a turn covers the same footprint
        _turn(sim, 1, yaw=np.pi / 2)  # the square can: a quarter turn does too
        _turn(sim, 2, yaw=np.pi / 2)  # 70 x 50 mm: a quarter turn does not
        verdict = judge_goal(sim, scene.goal, cfg)
        assert verdict.yaw == pytest.approx([0.0, 0.0, np.pi / 2], abs=1e-6)
        assert verdict.at_goal.tolist() == [True, True, False]
        sim.set_poses(scene.goal)
        _turn(sim, 1, roll=0.15)  # tipped 0.15 rad about its centre: the centre stays put
        verdict = judge_goal(sim, scene.goal, cfg)
        assert verdict.tilt[1] == pytest.approx(0.15, abs=1e-6)
        assert verdict.at_goal.tolist() == [True, False, True]
        sim.set_poses(scene.goal)
        _turn(sim, 1, roll=np.pi)  # upside down: the same cuboid in the same space
        _turn(sim, 2, roll=np.pi / 2)  # on its side: 100 mm tall standing, 50 mm lying
        verdict = judge_goal(sim, scene.goal, cfg)
        assert verdict.tilt[1:] == pytest.approx([0.0, np.pi / 2], abs=1e-6)
        assert verdict.at_goal.tolist() == [True, True, False]


def test_look_alike_objects_share_their_goals_out_and_a_swap_is_no_failure():
    # Two cans of one size with their goals swapped stand exactly as the goal layout does; a
    # third box of another size moved onto a can's goal is still off its own.
    cfg = SimConfig()
    sizes = np.array([[0.07, 0.07, 0.1], [0.07, 0.07, 0.1], [0.07, 0.05, 0.1]])
    pos = np.array([[0.2, 0.3, 0.0], [0.5, 0.3, 0.0], [0.5, 0.6, 0.0]])
    goal = pos[[1, 0, 2]]
    with SimScene(cfg) as sim:
        sim.load(Scene(["c", "c", "b"], sizes, pos, goal, Table()))
        verdict = judge_goal(sim, goal, cfg)
        assert verdict.solved and verdict.error.max() < 1e-9
        sim.set_pose(1, [0.3, 0.6, 0.0])  # one can 20 cm off either goal
        verdict = judge_goal(sim, goal, cfg)
        assert verdict.at_goal.tolist() == [False, True, True]
        assert verdict.error[0] == pytest.approx(np.hypot(0.5 - 0.3, 0.6 - 0.3), abs=1e-9)  # goal 0: body 1


def _rollout(tmp_path, monkeypatch, *overrides: str) -> tuple[dict, list[dict], list[np.ndarray]]:
    """A rollout whose settled bodies are also read directly from PyBullet at each episode's end."""
    final: list[np.ndarray] = []  # per episode: (n, 2) distance to the goal pose and tilt, read here
    finish = SimWorld.finish

    def recording(world: SimWorld, state: Scene) -> bool:
        success = finish(world, state)
        rows = []
        for i, body in enumerate(world.sim.body_ids):
            centre, quat = p.getBasePositionAndOrientation(body, physicsClientId=world.sim.client)
            bottom = np.array(centre) - [0.0, 0.0, state.sizes[i, 2] / 2]
            up = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[2, 2]
            rows.append([np.linalg.norm(bottom - state.goal[i]), np.arccos(np.clip(up, -1, 1))])
        final.append(np.array(rows))
        return success

    monkeypatch.setattr(SimWorld, "finish", recording)
    out = tmp_path / "out"
    cfg = to_schema(compose_config("rollout", [f"out={out}", "progress=false", "log=false", *overrides]))
    rollout(cfg)
    metrics = json.loads((out / keys.METRICS_JSON).read_text())
    return metrics, pq.read_table(out / keys.EPISODES_FILE).to_pylist(), final


def _consistent(rows: list[dict], final: list[np.ndarray]) -> None:
    """A reported success has every body within 1 cm and 0.1 rad of its goal, as PyBullet has it."""
    assert len(rows) == len(final)
    for row, bodies in zip(rows, final):
        inside = bool((bodies[:, 0] <= 0.01).all() and (bodies[:, 1] <= 0.1).all())
        assert row["success"] == inside
        assert row["success"] == (row["reason"] == "solved")
        assert row[keys.SIM_AT_GOAL] == int(((bodies[:, 0] <= 0.01) & (bodies[:, 1] <= 0.1)).sum())


@pytest.mark.parametrize(
    "loop", [("perception=camera", "executor=teleport"), ("perception=truth", "executor=arm")]
)
def test_a_box_knocked_off_its_goal_after_the_last_look_is_never_reported_solved(tmp_path, monkeypatch, loop):
    finish = SimWorld.finish

    pushed: list[float] = []

    def knocked(world: SimWorld, state: Scene) -> bool:  # after the robot's last look, unseen
        pushed.append(_knock(world, 0, state.goal))
        return finish(world, state)

    monkeypatch.setattr(SimWorld, "finish", knocked)
    overrides = [*loop, "world=sim", "n_objects=3", "episodes=3"]
    metrics, rows, final = _rollout(tmp_path, monkeypatch, *overrides)
    _consistent(rows, final)
    assert [r["reason"] for r in rows] == [keys.OUTCOME_OFF_GOAL] * 3
    assert all(r[keys.SIM_BELIEF_SOLVED] and not r["success"] for r in rows)
    assert [r[keys.SIM_GOAL_ERROR_MAX] for r in rows] == pytest.approx(pushed, abs=2e-3)
    sim = metrics[keys.METRICS_SIM]
    assert metrics["success_rate"] == 0.0 and sim["belief_success_rate"] == 1.0
    assert sim["false_successes"] == 3 and sim["false_failures"] == 0
    assert sim["outcomes"][keys.OUTCOME_OFF_GOAL] == 3


def test_a_box_knocked_during_the_episode_where_the_robot_cannot_see_it_is_never_reported_solved(
    tmp_path, monkeypatch
):
    # At the second look the first object that stands at its goal is pushed 12 cm, and the robot's
    # perception is made blind to it from then on (it keeps believing the goal pose): the policy
    # believes the scene solved, the simulator does not.
    observe = SimWorld.observe
    blind: dict[int, int] = {}

    def knocking(world: SimWorld, state: Scene) -> Scene:
        if world.observations == 0:
            blind.clear()
        if world.observations == 1:
            at_goal = np.flatnonzero(np.abs(world.sim.poses() - state.goal).max(axis=1) < 1e-3)
            if len(at_goal):
                j = int(at_goal[0])
                blind[j] = j
                _knock(world, j, state.goal)
        out = observe(world, state)
        for j in blind:
            out.pos[j] = world.belief[j] = state.goal[j]
        return out

    monkeypatch.setattr(SimWorld, "observe", knocking)
    overrides = ["perception=camera", "executor=teleport", "n_objects=4", "episodes=6"]
    metrics, rows, final = _rollout(tmp_path, monkeypatch, *overrides)
    _consistent(rows, final)
    knocked = [r for r, bodies in zip(rows, final) if bodies[:, 0].max() >= KNOCK - 1e-3]
    assert knocked  # some episode had a box at its goal at the second look
    for row in knocked:
        assert not row["success"] and row[keys.SIM_BELIEF_SOLVED]
        assert row["reason"] == keys.OUTCOME_OFF_GOAL
    assert metrics[keys.METRICS_SIM]["false_successes"] == len(knocked)


def test_a_box_knocked_during_the_episode_in_view_is_seen_and_put_back(tmp_path, monkeypatch):
    # The same push, seen by the robot: it replans from what it sees, and the verdict agrees.
    observe = SimWorld.observe

    def knocking(world: SimWorld, state: Scene) -> Scene:
        if world.observations == 1:
            at_goal = np.flatnonzero(np.abs(world.sim.poses() - state.goal).max(axis=1) < 1e-3)
            if len(at_goal):
                _knock(world, int(at_goal[0]), state.goal)
        return observe(world, state)

    monkeypatch.setattr(SimWorld, "observe", knocking)
    overrides = ["perception=camera", "executor=teleport", "n_objects=4", "episodes=6"]
    metrics, rows, final = _rollout(tmp_path, monkeypatch, *overrides)
    _consistent(rows, final)
    assert metrics[keys.METRICS_SIM]["false_successes"] == 0
    assert all(row["success"] for row in rows)  # seen, replanned from what it saw, put back
