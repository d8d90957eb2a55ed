"""`pantry reproduce profile=sim_smoke`: the simulated section runs, is reported, and is reused."""

from __future__ import annotations

import json

import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.errors import PantryError
from pantry.reproduce.protocol import reproduce
from pantry.reproduce.sim import CONDITIONS, sim_configs


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "1")


def test_profile_sim_smoke_reports_every_policy_and_condition(tmp_path):
    out = tmp_path / "sim"
    cfg = to_schema(compose_config("reproduce", ["profile=sim_smoke", f"out={out}", "progress=false"]))
    reproduce(cfg, log=lambda line: None)
    folders = sorted(p.name for p in (out / "sim").iterdir() if p.is_dir())
    expected = sorted(f"{p}_{c}_n3" for p in cfg.sim_policies for c in CONDITIONS)
    assert folders == expected
    report = (out / "report" / keys.REPORT_FILE).read_text()
    section = report[report.index("## Simulation") :]
    for condition in CONDITIONS:
        assert f"| 3 | expert | {condition} |" in section
        assert f"| 3 | masked | {condition} |" in section
    assert "### Pose error of perception" in section and "### Seconds per step" in section
    assert "| step | CPU / step |" in section
    assert "instance masks" in section and "given the world's predicates" in section
    # success is the settled simulator's verdict, with its tolerances; the robot's own beside it
    assert "Judged at 10 mm from the goal pose, 0.1 rad of tilt, 0.1 rad of yaw." in section
    assert "| believed solved | false successes | false failures |" in section
    # the masked policy's model is named, with what it learnt from: world=sim's clearance, 0.05 m
    assert (
        "plan with `geometric` (geometric_s0, given the world's predicates, computed on the robot's belief), "
        "trained on 40 states of 2 object counts (2..3)"
    ) in section
    assert "gripper clearance 0.05 m (the model's: 0.05 m)" in section
    # the simulated rollouts stay out of the paper's rollout table
    assert "camera_noisy" not in report[: report.index("## Simulation")]
    metrics = out / "sim" / "expert_camera_n3" / keys.METRICS_JSON
    before = metrics.stat().st_mtime_ns
    reproduce(cfg, log=lambda line: None)  # a second run reuses every simulated rollout
    assert metrics.stat().st_mtime_ns == before
    sim = json.loads(metrics.read_text())[keys.METRICS_SIM]
    assert sim["pose_error"]["p50"] <= 5e-3


def test_sim_rows_pick_rollouts_by_folder_name(tmp_path):
    rows = ["expert_camera_n15", "masked_camera_noisy_n5"]
    overrides = ["profile=sim", f"out={tmp_path}", f"sim_rows=[{','.join(rows)}]"]
    jobs = sim_configs(to_schema(compose_config("reproduce", overrides)))
    assert [job.out for job in jobs] == [
        f"{tmp_path}/sim/masked_camera_noisy_n5",
        f"{tmp_path}/sim/expert_camera_n15",
    ]
    noisy, camera = jobs
    assert (noisy.policy.name, noisy.n_objects, noisy.perception, noisy.executor) == (
        "masked",
        5,
        "camera",
        "arm",
    )
    assert noisy.sim.camera.depth_noise > 0 and camera.sim.camera.depth_noise == 0
    with pytest.raises((ValueError, PantryError), match="sim_rows: 'expert_camera_n7' is not one of"):
        to_schema(compose_config("reproduce", ["profile=sim", "sim_rows=[expert_camera_n7]"]))


def test_sim_episodes_one_per_object_count(tmp_path):
    overrides = ["profile=sim", f"out={tmp_path}", "sim_episodes=[30,7]", "sim_rows=[]"]
    jobs = sim_configs(to_schema(compose_config("reproduce", overrides)))
    assert len(jobs) == 2 * 2 * len(CONDITIONS)  # both policies, every condition, 5 and 15 objects
    assert {(job.n_objects, job.episodes) for job in jobs} == {(5, 30), (15, 7)}
    for bad in ("sim_episodes=[30]", "sim_episodes=0", "sim_episodes=[30,0]"):
        with pytest.raises((ValueError, PantryError), match="sim_episodes must be a count in 1.."):
            to_schema(compose_config("reproduce", ["profile=sim", bad]))


def test_the_report_is_rewritten_when_a_simulated_row_changes(tmp_path):
    # the report's freshness stamp covers OUT/sim/<row>/: a run that adds a row (or its timing)
    # must not keep a report written before it
    from pantry.reproduce.protocol import _report_inputs

    (tmp_path / "train" / "geometric_s0").mkdir(parents=True)
    (tmp_path / "train" / "geometric_s0" / keys.METRICS_JSON).write_text("{}")
    before = _report_inputs(tmp_path)
    row = tmp_path / "sim" / "expert_camera_n5"
    row.mkdir(parents=True)
    (row / keys.METRICS_JSON).write_text('{"success_rate": 1.0}')
    added = _report_inputs(tmp_path)
    (row / "sim_timing.json").write_text('{"cpu_step_s": 1.0}')
    timed = _report_inputs(tmp_path)
    (row / keys.METRICS_JSON).write_text('{"success_rate": 0.5}')
    assert len({before, added, timed, _report_inputs(tmp_path)}) == 4
