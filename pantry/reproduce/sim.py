"""The simulated loop of `pantry reproduce` (profile=sim): the arm with truth and camera perception.

    sim_configs(cfg)    # one RolloutConfig per object count x policy x condition (or those of cfg.sim_rows)
    sim_rollout(job)    # its metrics (reused when OUT/sim/<name> holds this very rollout)

Conditions: `truth` (the simulator's poses), `camera` (noise-free depth) and
`camera_noisy` (cfg.sim_depth_noise, cfg.sim_dropout); every one with
`executor=arm` on cfg.sim_world, the same scenes for every policy (rollout_seed).
The model policies use the first seed's run of `rollout_model`. Outputs go to
OUT/sim/<policy>_<condition>_n<n>/; the report's simulation section reads them.
"""

from __future__ import annotations

import json
from pathlib import Path

from pantry import keys
from pantry.config import (
    MODEL_POLICIES,
    SIM_CONDITIONS,
    CameraConfig,
    PolicyConfig,
    ReproduceConfig,
    RolloutConfig,
    SimConfig,
)
from pantry.errors import PantryError
from pantry.outputs import check_out
from pantry.provenance import read_provenance

CONDITIONS = SIM_CONDITIONS  # truth, camera, camera_noisy: perception, and the camera's depth noise
LOG_START = (
    "1767225600000000000"  # 2026-01-01 UTC in ns: a fixed log clock, the same protocol writes the same logs
)
TIMING_FILE = "sim_timing.json"  # pantry.sim.loop_metrics.TIMING_FILE (not imported: it loads pyarrow)


def sim_configs(cfg: ReproduceConfig) -> list[RolloutConfig]:
    run = f"{cfg.out}/train/{cfg.rollout_model}_s{cfg.seeds[0]}"
    episodes = cfg.sim_episodes
    if isinstance(episodes, int):
        episodes = [episodes] * len(cfg.sim_objects)
    per_count = dict(zip(cfg.sim_objects, episodes, strict=True))
    jobs = []
    for n in cfg.sim_objects:
        for policy in cfg.sim_policies:
            for condition in CONDITIONS:
                name = f"{policy}_{condition}_n{n}"
                if cfg.sim_rows and name not in cfg.sim_rows:
                    continue
                noisy = condition == "camera_noisy"
                camera = CameraConfig(
                    depth_noise=cfg.sim_depth_noise if noisy else 0.0,
                    dropout=cfg.sim_dropout if noisy else 0.0,
                )
                jobs.append(
                    RolloutConfig(
                        run=run if policy in MODEL_POLICIES else "",
                        policy=PolicyConfig(name=policy),
                        n_objects=n,
                        episodes=per_count[n],
                        seed=cfg.rollout_seed,
                        out=f"{cfg.out}/sim/{name}",
                        progress=False,
                        log_start=LOG_START,
                        world=cfg.sim_world,
                        world_from_run=False,
                        expert=cfg.expert,
                        perception="truth" if condition == "truth" else "camera",
                        executor="arm",
                        sim=SimConfig(camera=camera),
                        overwrite=True,
                    )
                )
    return jobs


def sim_done(job: RolloutConfig) -> dict | None:
    """The metrics of an earlier rollout of `job` (same config, same checkpoint), else None."""
    from pantry.rollout.outputs import content_config

    out = Path(job.out)
    try:
        existing = check_out(out, "rollout")
        # the manifest holds the config as JSON: compare like with like (tuples read back as lists)
        if existing is None or existing.config != json.loads(json.dumps(content_config(job))):
            return None
        if job.run:
            from pantry.train.checkpoint import checkpoint_sha256

            recorded = read_provenance(out).get("inputs", {}).get("checkpoint_sha256")
            if recorded != checkpoint_sha256(job.run):
                return None
        if (out / TIMING_FILE).is_file():
            return json.loads((out / keys.METRICS_JSON).read_text())
    except (OSError, ValueError, PantryError):
        pass
    return None


def sim_rollout(job: RolloutConfig) -> dict:
    done = sim_done(job)
    if done is not None:
        return done
    from pantry.rollout.runner import rollout

    return rollout(job).metrics
