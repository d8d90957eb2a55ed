"""The paper's protocol end to end: generate, train x seeds, evaluate zero-shot, report.

Every stage reuses outputs that already exist with the same config (datasets by
config, runs by config and data fingerprint, evaluations by checkpoint and data
hashes), so an interrupted `pantry reproduce` picks up where it stopped.
"""

from __future__ import annotations

import concurrent.futures as futures
import dataclasses
import hashlib
import importlib
import json
import pickle
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from omegaconf import OmegaConf

from pantry import keys
from pantry.atomic import write_text
from pantry.config import (
    EvaluateConfig,
    GenerateConfig,
    PolicyConfig,
    ReproduceConfig,
    RolloutConfig,
    TrainConfig,
    model_config,
)
from pantry.dataset import ensure_dataset
from pantry.errors import PantryError
from pantry.evaluate.datasets import evaluation_datasets, generator_config, previous_evaluation
from pantry.outputs import claim_folder
from pantry.processes import worker_context
from pantry.provenance import read_provenance
from pantry.reproduce.reference import fit_and_score, reference_done
from pantry.reproduce.sim import TIMING_FILE as SIM_TIMING_FILE
from pantry.train.state import checkpoint_sha256, finished, identity, resumable, untouched

Log = Callable[[str], None]
STAGE_SECONDS = "stage_seconds.json"  # wall time per stage, read by the report's beyond section
OPTIMAL_TABLES = ("plan_lengths.parquet", "strategies.parquet")  # OUT/optimal/: plans against the shortest


@dataclass(eq=False)
class Task:
    """One job of a stage, sent to a worker once every task it comes `after` is done."""

    stage: str
    function: Callable
    job: Callable[[], object]  # builds the job's argument, once the tasks before it are done
    after: tuple[Task, ...] = ()
    current: Callable | None = None  # the result of the job when it is already done, else None
    result: object = None
    done: bool = False


# What every worker imports for its jobs (torch with them): a fork server imports them once
# and forks the workers from it, so two workers cost one import (about 2 CPU s), not two.
# pandas too: pyarrow imports it to build any array (a quarter of a CPU second per process).
WORKER_PRELOAD = ["pantry.train.loop", "pantry.evaluate.zero_shot", "pantry.rollout.runner", "pandas"]


class Workers:
    """One pool of worker processes for every stage, started when a stage first has work.

    Forked from a fork server that has imported the workers' modules and run nothing
    (so no torch thread pool is forked), where the platform has one; spawned elsewhere.
    A stage whose jobs are all up to date never starts it; `start` starts it ahead of
    the first job when the caller knows that there is work.
    """

    def __init__(self, workers: int, on_start: Callable[[], None] | None = None) -> None:
        self.workers = workers
        self.on_start = on_start  # called once, when this process hands the pool its first job
        self._pool: futures.ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        self._starting: threading.Thread | None = None

    def start(self) -> None:
        """Start the workers now, in a thread, where the caller knows that work is coming.

        The fork server's imports take seconds of one core; meanwhile this process goes
        on with its own serial work (the data, the plan) on the other, and the first
        task finds its worker ready instead of waiting for it.
        """
        if self.workers > 1 and self._pool is None and self._starting is None:
            self._starting = threading.Thread(target=self._spawn, daemon=True)
            self._starting.start()

    def _spawn(self) -> None:
        pool = self._executor()
        # A process pool forks its workers as tasks arrive: one trivial task per worker,
        # all in flight at once, forks them all.
        try:
            for done in [pool.submit(_nothing, k) for k in range(self.workers)]:
                done.result()
        except Exception:  # a broken pool: the first real job meets the same error and reports it
            pass

    def inline(self, jobs: int | None = None) -> bool:
        """Whether jobs run in this process rather than on the workers: with one worker, or
        for a map of `jobs` <= 1 (a pool would only add its start-up)."""
        return self.workers <= 1 or (jobs is not None and jobs <= 1)

    def slots(self) -> int:
        """How many jobs may be in flight at once."""
        return self.workers

    def map(self, function: Callable, jobs: list, current: Callable | None = None) -> list:
        """`function(job)` for every job; `current(job)`, checked here first, gives the
        result of a job that is already done (or None), so only the rest go to workers."""
        results: list = [current(job) if current else None for job in jobs]
        todo = [i for i, r in enumerate(results) if r is None]
        if self.inline(len(todo)):
            for i in todo:
                results[i] = function(jobs[i])
            return results
        for i, result in zip(todo, self._executor().map(function, [jobs[i] for i in todo]), strict=True):
            results[i] = result
        return results

    def run(self, tasks: list[Task], log: Log) -> None:
        """Every task, each as soon as the tasks it comes after are done.

        The stages overlap: a worker that is free takes the first ready task in the
        order of `tasks` (their priority), whatever its stage, so no core waits at a
        stage's end while another stage has work. A task whose `current` says it is
        done never goes to a worker. Each stage logs its `[stage] 12.3 s` line, from
        its first task's start to its last task's end, when its last task is done, and
        its `[stage, CPU] 4.5 s` line: the CPU seconds its tasks took in the workers (on a
        shared machine the wall time says how busy it was, the CPU time what the work costs).
        """
        left = Counter(task.stage for task in tasks)
        began: dict[str, float] = {}
        cpu: Counter = Counter()
        waiting, running = list(tasks), {}

        def finish(task: Task, result: object, seconds: float = 0.0) -> None:
            task.result, task.done = result, True
            left[task.stage] -= 1
            cpu[task.stage] += seconds
            if not left[task.stage]:
                log(f"[{task.stage}] {time.perf_counter() - began[task.stage]:.1f} s")
                log(f"[{task.stage}, CPU] {cpu[task.stage]:.1f} s")

        while waiting or running:
            ready = [task for task in waiting if all(before.done for before in task.after)]
            if not ready and not running:
                raise RuntimeError("tasks wait for tasks that are not among them")
            for task in ready:
                if len(running) >= self.slots():
                    break  # the rest wait for a free worker, so a task ready later can go first
                waiting.remove(task)
                began.setdefault(task.stage, time.perf_counter())
                job = task.job()
                result = task.current(job) if task.current else None
                if result is not None:
                    finish(task, result)
                elif self.inline():
                    finish(task, *_cpu_timed(task.function, job))
                else:
                    running[self._executor().submit(_cpu_timed, task.function, job)] = task
            if running:
                finished, _ = futures.wait(running, return_when=futures.FIRST_COMPLETED)
                for future in finished:
                    finish(running.pop(future), *future.result())

    def _executor(self) -> futures.ProcessPoolExecutor:
        starting = self._starting
        if starting is not None and starting is not threading.current_thread():
            starting.join()  # the workers it forks are this pool's: wait for them
            self._starting = None
        with self._lock:
            if self._pool is None:
                context = worker_context(WORKER_PRELOAD)
                self._pool = futures.ProcessPoolExecutor(max_workers=self.workers, mp_context=context)
            # once this process hands out its first job: not beside its own serial work
            if self.on_start is not None and threading.current_thread() is not starting:
                on_start, self.on_start = self.on_start, None
                on_start()
        return self._pool

    def close(self) -> None:
        if self._starting is not None:
            self._starting.join()
            self._starting = None
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def make_workers(cfg: ReproduceConfig) -> Workers:
    """The protocol's executor: `jobs` local processes, or tasks on a Ray cluster (executor=ray)."""
    if cfg.executor == "ray":
        from pantry.reproduce.on_ray import RayWorkers  # imports ray: only when asked for

        # a cluster of this machine (no ray_address) gets `jobs` CPUs, as the local pool would
        return RayWorkers(cfg.ray_address, cfg.ray_retries, on_start=_warm_report, num_cpus=cfg.jobs)
    return Workers(cfg.jobs, on_start=_warm_report)


def _nothing(k: int) -> int:
    return k


def _cpu_timed(function: Callable, job: object) -> tuple[object, float]:
    """`function(job)` and the CPU seconds it took in this process (a worker runs one job at a time)."""
    start = time.process_time()
    result = function(job)
    return result, time.process_time() - start


def _timed(name: str, log: Log, work: Callable[[], object]) -> object:
    start, cpu = time.perf_counter(), time.process_time()
    result = work()
    log(f"[{name}] {time.perf_counter() - start:.1f} s")
    log(f"[{name}, CPU] {time.process_time() - cpu:.1f} s")  # this process's (a child's not)
    return result


def _warm_report() -> None:
    """Import the report's modules (matplotlib: about a second) in a thread of this otherwise
    idle process while the workers run, so that the report, the protocol's one serial stage
    at the end, does not wait for them."""
    threading.Thread(target=importlib.import_module, args=("pantry.report.write",), daemon=True).start()


def train_configs(
    cfg: ReproduceConfig,
    train_data: list[str],
    models: list[str] | None = None,
    seeds: list[int] | None = None,
    epochs: int | None = None,
    root: str = "train",
    tag: str = "",
) -> list[TrainConfig]:
    """One training run per model and seed, under OUT/<root>/<model><tag>_s<seed>.

    The main runs (`epochs` not given) of a model that cfg.model_runs names train as it says:
    on their own datasets (`main_data`) where it sets train_graphs, with its epochs, seeds and
    options; a learning-curve run (epochs given) trains on `train_data` with the options of
    its model's main runs."""
    runs = []
    for name in cfg.models if models is None else models:
        # conf/model/<name>.yaml, as `pantry train model=<name>` builds it; the mlp's input
        # width follows the training scenes, geometric's clearance the world they come from
        extra = {"n_objects": cfg.train_objects[0]} if name == "mlp" else {}
        if name == "geometric":
            extra = {"clearance": cfg.world.gripper_clearance}
        model = model_config(name, **extra)
        own = cfg.runs_of(name)
        data = train_data
        if epochs is None and _own_data(cfg, name):
            data = [g.out for g in model_generators(cfg, name, own["train_graphs"], cfg.data_root)]
        for seed in (own["seeds"] if epochs is None else cfg.seeds) if seeds is None else seeds:
            runs.append(
                TrainConfig(
                    data=list(data),
                    seed=seed,
                    epochs=own["epochs"] if epochs is None else epochs,
                    batch_size=cfg.batch_size,
                    lr=cfg.lr,
                    split=cfg.split,
                    out=f"{cfg.out}/{root}/{name}{tag}_s{seed}",
                    progress=False,
                    model=model,
                    **{"overwrite": cfg.overwrite, **own["train_options"]},
                )
            )
    return runs


def main_data(cfg: ReproduceConfig, graphs: int | None = None) -> list[str]:
    """The main runs' training datasets, one per count of train_objects: DATA_ROOT/n<N>_s<seed>
    with train_graphs states each, DATA_ROOT/n<N>_g<graphs>_s<seed> for another size (a model
    of cfg.model_runs)."""
    size = "" if graphs in (None, cfg.train_graphs) else f"_g{graphs}"
    return [f"{cfg.data_root}/n{n}{size}_s{cfg.train_seed}" for n in cfg.train_objects]


def model_generators(cfg: ReproduceConfig, name: str, graphs: int, root: str) -> list[GenerateConfig]:
    """`pantry generate` of model option `name`'s training data of `graphs` states per count:
    in the protocol's world (root/n<N>_g<graphs>_s<seed>), or, where cfg.model_runs gives it
    worlds_per_count, split over that many worlds drawn around it (pantry.dataset.varied:
    root/varied_g<graphs>_w<W>_b<B>_s<seed>/n<N>_w<i>)."""
    own = cfg.runs_of(name)
    if own["worlds_per_count"]:
        from pantry.dataset.varied import varied_datasets  # only a profile that asks for it needs it

        w, b = own["worlds_per_count"], own["base_share"]
        folder = f"{root}/varied_g{graphs}_w{w}_b{b}_s{cfg.train_seed}"
        made = varied_datasets(cfg.world, cfg.expert, cfg.train_objects, graphs, w, cfg.train_seed, folder, b)
        return [dataclasses.replace(g, progress=cfg.progress, overwrite=cfg.overwrite) for g in made]
    base = {"world": dataclasses.asdict(cfg.world), "expert": dataclasses.asdict(cfg.expert)}
    paths = [f"{root}/n{n}_g{graphs}_s{cfg.train_seed}" for n in cfg.train_objects]
    if root == cfg.data_root:
        paths = main_data(cfg, graphs)
    return [
        dataclasses.replace(
            generator_config(base, n, graphs, cfg.train_seed, path, cfg.progress), overwrite=cfg.overwrite
        )
        for n, path in zip(cfg.train_objects, paths, strict=True)
    ]


def _own_data(cfg: ReproduceConfig, name: str) -> bool:
    """Whether model option `name`'s main runs train on data of their own (cfg.model_runs)."""
    own = cfg.runs_of(name)
    return name in cfg.model_runs and (
        own["train_graphs"] != cfg.train_graphs or bool(own["worlds_per_count"])
    )


def main_generators(cfg: ReproduceConfig) -> list[GenerateConfig]:
    """`pantry generate` of every main run's training datasets: train_graphs per count, and
    each other size or set of worlds that cfg.model_runs asks for (each dataset once)."""
    gens = model_generators(cfg, "", cfg.train_graphs, cfg.data_root)
    for name in cfg.model_runs:
        if _own_data(cfg, name):
            gens += model_generators(cfg, name, cfg.runs_of(name)["train_graphs"], cfg.data_root)
    return list({g.out: g for g in gens}.values())


def rollout_configs(cfg: ReproduceConfig) -> list[RolloutConfig]:
    """Every policy at every object count, on the first seed's run of `rollout_model`; then
    those of cfg.model_rollouts, each on its model's first seed."""
    episodes = cfg.rollout_episodes
    if isinstance(episodes, int):
        episodes = [episodes] * len(cfg.rollout_objects)
    plans = [(cfg.rollout_model, cfg.rollout_policies, cfg.rollout_objects, episodes)]
    plans += [(s["model"], s["policies"], s["objects"], s["episodes"]) for s in cfg.model_rollouts]
    jobs = []
    for model, policies, objects, counts in plans:
        run = f"{cfg.out}/train/{model}_s{cfg.seeds[0]}"
        per_count = dict(zip(objects, counts, strict=True))
        jobs += [
            RolloutConfig(
                run=run,
                policy=PolicyConfig(name=policy),
                n_objects=n,
                episodes=per_count[n],
                seed=cfg.rollout_seed,
                out=f"{run}/rollout_{policy}_n{n}",
                progress=False,
                world=cfg.world,
                expert=cfg.expert,
            )
            for n in objects
            for policy in policies
        ]
    return jobs


def _rollout_done(job: RolloutConfig) -> dict | None:
    """The metrics of an earlier rollout of `job` with this very checkpoint, else None."""
    out = Path(job.out)
    try:
        done = read_provenance(out).get("inputs", {})
        checkpoint = checkpoint_sha256(job.run)
        same = (
            done.get("policy"),
            done.get("n_objects"),
            done.get("episodes"),
            done.get("seed"),
            done.get("checkpoint_sha256"),
        ) == (job.policy.name, job.n_objects, job.episodes, job.seed, checkpoint)
        finished = [out / name for name in (keys.METRICS_JSON, keys.EPISODES_FILE, keys.ROLLOUT_MCAP)]
        if same and all(path.is_file() for path in finished):
            return json.loads((out / keys.METRICS_JSON).read_text())
    except (OSError, ValueError):
        pass
    return None


def _solve_scenes(job: RolloutConfig) -> bytes:
    """The SceneMemo of `job`'s scenes, pickled: the expert solves them once for every
    policy's rollout.

    With the protocol's world and expert, which its runs were trained in: so it needs no
    run and can go before the training ends (a memo of another world would only miss).
    Pickled here and unpickled only by the rollouts' workers: this process passes the bytes
    on, and unpickling a memo would import pantry.rollout.runner, and torch with it."""
    from pantry.rollout.runner import SceneMemo

    alone = dataclasses.replace(job, run="", world_from_run=False, policy=PolicyConfig(name="expert"))
    return pickle.dumps(SceneMemo().fill(alone), protocol=pickle.HIGHEST_PROTOCOL)


def _rollout(job_and_scenes: tuple) -> dict:
    """Roll out a job on the solved scenes given with it, pickled (the expert solves the rest)."""
    job, scenes = job_and_scenes
    from pantry.rollout.runner import rollout

    return rollout(job, None if scenes is None else pickle.loads(scenes)).metrics


def _rollout_there(job_and_scenes: tuple) -> dict | None:
    return _rollout_done(job_and_scenes[0])


def _train_many(runs: list[TrainConfig]) -> list[dict]:
    from pantry.train.loop import train_many  # imported in the worker (the fork server preloads it)

    timing: dict[str, float] = {}
    cpu = time.process_time()  # this worker's CPU time (one training thread): the budget
    # a run this job's earlier attempt left interrupted (its process or node died) continues
    finals = train_many([resumable(run) for run in runs], timing)
    cpu = (time.process_time() - cpu) / len(runs)  # seeds stacked in one job share it
    return [
        final | {"seconds_per_epoch": timing.get(run.out), "cpu_seconds": cpu if run.out in timing else None}
        for run, final in zip(runs, finals, strict=True)
    ]


def evaluate_run(cfg: EvaluateConfig) -> list[dict]:
    """pantry.evaluate.zero_shot.evaluate_run, imported (with torch) only when a run is scored."""
    from pantry.evaluate.zero_shot import evaluate_run as score

    return score(cfg)


def _trained(runs: list[TrainConfig]) -> list[dict] | None:
    """The final metrics of `runs` when every one is finished with this config, else None.

    The manifest says so without torch for a run plainly up to date; any other run is
    decided by run_state, which reads its checkpoint."""
    if any(untouched(run) for run in runs):
        return None  # a new run: no need to ask run_state (and import torch) about the rest
    finals = []
    for run in runs:
        if not finished(run):
            from pantry.train.loop import run_state  # torch: only for a run not plainly done

            try:
                if run_state(run) != "done":
                    return None
            except PantryError:
                return None  # the worker reports it
        # metrics.json holds numbers only: what the run is comes from its config, as train_many says it
        done = json.loads((Path(run.out) / keys.METRICS_JSON).read_text())
        finals.append(done | identity(run) | {"up_to_date": True})
    return finals


def _eval_datasets_job(job: tuple[EvaluateConfig, list[str]]) -> list[str]:
    evaluation, train_data = job
    return evaluation_datasets(evaluation, train_data)


def _eval_datasets_there(job: tuple[EvaluateConfig, list[str]]) -> list[str] | None:
    evaluation, train_data = job
    paths = evaluation_datasets(evaluation, train_data, generate=False)
    return None if None in paths else paths


def _report_inputs(out: Path) -> str:
    """sha256 over every file a report reads (metrics, evaluations, episodes): its freshness."""
    digest = hashlib.sha256()
    names = (keys.METRICS_JSON, keys.METRICS_PARQUET, keys.EVALUATION_FILE, keys.EPISODES_FILE)
    found = [p for name in names for p in (out / "train").rglob(name)]
    # profile=beyond's tables beside the runs: plans against the shortest, the learning curve
    found += [*(out / "optimal").glob("*.parquet"), out / keys.CURVE_DIR / keys.LEARNING_CURVE_FILE]
    # the rule-based reference and the unseen worlds (their labels, evaluations and rollouts)
    found += [*(out / keys.REFERENCE_DIR).glob("*"), *(out / keys.WORLDS_DIR).glob("*/" + keys.WORLD_LABELS)]
    found += [p for name in names for p in (out / keys.WORLDS_DIR).rglob(name)]
    # profile=sim's rollouts (OUT/sim/<row>/) and their timing files: a run that adds or reruns a
    # row must rewrite the report's simulation section (without them a stale report was kept)
    found += [p for name in (*names, SIM_TIMING_FILE) for p in (out / "sim").glob("*/" + name)]
    for path in sorted(p for p in found if p.is_file()):
        digest.update(str(path.relative_to(out)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _recording(log: Log, seconds: dict[str, float]) -> Log:
    """`log`, also keeping each `[stage] 12.3 s` line's seconds in `seconds`."""

    def record(line: str) -> None:
        if line.startswith("[") and line.endswith(" s") and "] " in line:
            stage, value = line[1:-2].split("] ", 1)
            seconds[stage] = float(value)
        log(line)

    return record


def _optimality(cfg: ReproduceConfig) -> None:
    """OUT/optimal/{plan_lengths,strategies}.parquet (pantry.rollout.optimality)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pantry.atomic import write_bytes
    from pantry.rollout.optimality import plan_length_rows, strategy_rows

    out = Path(cfg.out) / "optimal"
    run = f"{cfg.out}/train/{cfg.rollout_model}_s0"
    tables = {
        OPTIMAL_TABLES[0]: plan_length_rows(
            run, cfg.world, cfg.expert, cfg.optimal_objects, cfg.optimal_scenes, cfg.optimal_seed
        ),
        OPTIMAL_TABLES[1]: strategy_rows(
            cfg.world, cfg.expert.grid_step, cfg.strategy_objects, cfg.optimal_scenes, cfg.optimal_seed
        ),
    }
    for name, rows in tables.items():
        if rows:
            sink = pa.BufferOutputStream()
            pq.write_table(pa.Table.from_pylist(rows), sink, compression="zstd")
            write_bytes(out / name, sink.getvalue().to_pybytes())


def curve_epochs(cfg: ReproduceConfig, graphs: int, model: str = "") -> int:
    """Epochs of a learning-curve run of `model` on `graphs` states per count: about its main
    runs' number of optimiser steps, at most `curve_epoch_factor` times their epochs."""
    own = cfg.runs_of(model)
    return min(cfg.curve_epoch_factor * own["epochs"], -(-own["epochs"] * own["train_graphs"] // graphs))


@dataclass
class CurvePlan:
    """The learning curve's runs (seed 0 of each of curve_models on each of its curve_graphs),
    each with the datasets it trains on, and every point of the curve: (model, run folder,
    states per count, epochs), the main run of seed 0 the largest."""

    runs: list[TrainConfig]
    data: list[list[GenerateConfig]]
    points: list[tuple[str, str, int, int]]


def curve_plan(cfg: ReproduceConfig) -> CurvePlan:
    seed = cfg.seeds[0]
    plan = CurvePlan([], [], [])
    sizes = {model: cfg.runs_of(model)["curve_graphs"] for model in cfg.curve_models}
    for graphs in sorted({g for per_model in sizes.values() for g in per_model}):
        for model in [m for m in cfg.curve_models if graphs in sizes[m]]:
            # the main runs' kind of data (one world, or varied ones), smaller
            gens = model_generators(cfg, model, graphs, f"{cfg.data_root}/{keys.CURVE_DIR}")
            gens = [dataclasses.replace(gen, overwrite=False) for gen in gens]
            epochs = curve_epochs(cfg, graphs, model)
            data = [g.out for g in gens]
            for run in train_configs(
                cfg, data, [model], [seed], epochs, root=keys.CURVE_DIR, tag=f"_g{graphs}"
            ):
                plan.runs.append(run)
                plan.data.append(gens)
                plan.points.append((model, run.out, graphs, epochs))
    for model in cfg.curve_models:
        own = cfg.runs_of(model)
        plan.points.append((model, f"{cfg.out}/train/{model}_s{seed}", own["train_graphs"], own["epochs"]))
    return plan


def write_curve(cfg: ReproduceConfig, points: list[tuple[str, str, int, int]]) -> None:
    """OUT/curve/learning_curve.parquet: fresh-state accuracy of `curve_models` against the
    number of training states, from each point's evaluation (seed 0)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pantry.atomic import write_bytes

    rows = []
    for model, run_out, graphs, epochs in points:
        path = Path(run_out) / "eval" / keys.EVALUATION_FILE
        if not path.is_file():
            continue
        for row in pq.read_table(path).to_pylist():
            if row["n_objects"] in cfg.curve_objects and row.get("applicable", True):
                rows.append(
                    {
                        "model": model,
                        "train_states": graphs * len(cfg.train_objects),
                        "n_objects": int(row["n_objects"]),
                        "accuracy": float(row["accuracy"]),
                        "epochs": epochs,
                    }
                )
    if rows:
        sink = pa.BufferOutputStream()
        pq.write_table(pa.Table.from_pylist(rows), sink, compression="zstd")
        write_bytes(Path(cfg.out) / keys.CURVE_DIR / keys.LEARNING_CURVE_FILE, sink.getvalue().to_pybytes())


def _generated_all(gens: list[GenerateConfig]) -> list[str]:
    return [_generated(gen) for gen in gens]


def _generated_all_there(gens: list[GenerateConfig]) -> list[str] | None:
    done = [_generated_there(gen) for gen in gens]
    return None if None in done else done


def _variant(run: str) -> str:
    """The conf/model option of run folder <option>[_g<k>]_s<seed>."""
    name = Path(run).name.rsplit("_s", 1)[0]
    return name.rsplit("_g", 1)[0] if "_g" in name else name


def _count_of(path: str) -> int | None:
    from pantry.dataset.reader import read_info

    try:
        return int(read_info(path)["config"]["n_objects"])
    except (KeyError, TypeError, ValueError, OSError):
        return None


def reproduce(cfg: ReproduceConfig, log: Log = print) -> dict:
    """Run the whole protocol into `cfg.out`; returns paths and headline figures."""
    start = time.perf_counter()
    # OUT holds the runs, evaluations, rollouts and report, each a committed output of its own.
    claim_folder(cfg.out, "reproduce", files=protocol_files(cfg))
    log = _recording(log, stage_seconds := {})
    train_data = main_data(cfg)
    gens = main_generators(cfg)
    evaluation = EvaluateConfig(
        run="",
        n_objects=list(cfg.eval_objects),
        n_graphs=cfg.eval_graphs,
        seed=cfg.eval_seed,
        data_root=f"{cfg.data_root}/eval",
        progress=False,
    )
    workers = make_workers(cfg)
    # A run never started needs the workers for certain: they start now, in a thread, while
    # this process makes the data (a protocol whose work shows only later starts them then).
    early = any(untouched(run) for run in train_configs(cfg, train_data))
    if early:
        workers.start()
    try:
        _timed("generate training data", log, lambda: [ensure_dataset(gen) for gen in gens])
        made = None  # the evaluation datasets' paths, when this process made them
        if early:  # the fork server is still importing: the evaluation data takes no worker's time
            made = _timed(
                "generate evaluation data", log, lambda: evaluation_datasets(evaluation, train_data)
            )
        eval_data, runs, trained = _run_stages(cfg, log, workers, evaluation, train_data, stage_seconds, made)
    finally:
        workers.close()
    write_text(Path(cfg.out) / "reproduce.yaml", OmegaConf.to_yaml(OmegaConf.structured(cfg)))
    log(f"[total] {time.perf_counter() - start:.1f} s")
    return {
        "train_data": train_data,
        "eval_data": eval_data,
        "runs": [r.out for r in runs],
        # metrics.json holds numbers only: the model is the run folder's conf/model option
        # what the train stage returned: checking every run again would load each checkpoint twice
        "finals": [{"model": Path(run.out).name.rsplit("_s", 1)[0]} | final for run, final in trained],
        "report": str(Path(cfg.out) / "report"),
    }


def protocol_files(cfg: ReproduceConfig) -> tuple[str, ...]:
    """The files the protocol writes into OUT beside its nested outputs (runs, evaluations,
    rollouts, the report), for OUT's manifest: without them a second run would find them
    unlisted and refuse the folder. Labels of worlds an earlier profile had stay listed."""
    from pantry.reproduce.reference import TREE_INFO, TREE_TABLE

    files = ["reproduce.yaml", keys.REPORT_INPUTS, STAGE_SECONDS]
    files += [f"optimal/{name}" for name in OPTIMAL_TABLES]
    files += [f"{keys.CURVE_DIR}/{keys.LEARNING_CURVE_FILE}"]
    files += [f"{keys.REFERENCE_DIR}/{name}" for name in (TREE_TABLE, TREE_INFO)]
    worlds = set(cfg.world_variants) | {p.parent.name for p in (Path(cfg.out) / keys.WORLDS_DIR).glob("*/*")}
    files += [f"{keys.WORLDS_DIR}/{name}/{keys.WORLD_LABELS}" for name in sorted(worlds)]
    return tuple(files)


def runs_by_model(runs: list[TrainConfig]) -> list[list[TrainConfig]]:
    """The runs grouped by model: each group's seeds train as one stack in one worker."""
    groups: dict[str, list[TrainConfig]] = {}
    for run in runs:
        groups.setdefault(Path(run.out).name.rsplit("_s", 1)[0], []).append(run)  # conf/model option
    return list(groups.values())


ROLLOUT_ORDER = {"random": 0, "masked": 1}  # the longest rollouts of a count first (the rest after)


class _Plan:
    """The protocol's jobs up to the report as tasks for `Workers.run`, in priority order.

    Generating the evaluation data, training and solving the rollout scenes depend
    on nothing; an evaluation waits for its run and the evaluation data, a rollout
    for the run it rolls out and its count's solved scenes. First in the order: the
    training of the rolled-out run and the scenes, so that the rollouts (the
    protocol's longest single jobs) start early; the evaluations last.
    """

    def __init__(
        self,
        cfg: ReproduceConfig,
        evaluation: EvaluateConfig,
        train_data: list[str],
        groups: list[list[TrainConfig]],
        rollouts: list[RolloutConfig],
        eval_data: list[str] | None = None,
    ) -> None:
        self.evaluation, self.train_data = evaluation, train_data
        self._eval_data = eval_data  # the evaluation datasets' paths, if they are made already
        runs = sum(groups, [])
        stage = f"train {len(runs)} runs"
        self.train = [Task(stage, _train_many, _constant(group), current=_trained) for group in groups]
        # One job per dataset: evaluation_datasets would generate them one after another.
        self.generate = [
            Task(
                "generate evaluation data",
                _eval_datasets_job,
                _constant((dataclasses.replace(evaluation, n_objects=[n]), train_data)),
                current=_eval_datasets_there,
            )
            for n in sorted(cfg.eval_objects, reverse=True)
            if eval_data is None
        ]
        self.evaluate = [
            Task(
                f"evaluate {len(runs)} runs",
                evaluate_run,
                self._evaluation(run),
                (task, *self.generate),
                current=previous_evaluation,
            )  # fmt: skip
            for task, group in zip(self.train, groups, strict=True)
            for run in group
        ]
        self.first: list[Task] = []  # the training of each rolled-out run, the scenes
        self.rollout: list[Task] = []
        stage = f"rollout {len(rollouts)} configs"
        solves: dict[int, Task] = {}
        # The expert solves each object count's scenes once (a job per count), for every
        # policy's rollout at that count; a count whose rollouts are all done needs none.
        # Scene k is the same for every job of a count (default_rng([seed, k])): the job with
        # the most episodes to do solves them for all.
        for job in sorted(rollouts, key=lambda j: (-j.n_objects, -j.episodes)):
            if job.n_objects not in solves and _rollout_done(job) is None:
                solves[job.n_objects] = Task(stage, _solve_scenes, _constant(job))
        order = sorted(rollouts, key=lambda j: (-j.n_objects, ROLLOUT_ORDER.get(j.policy.name, 2)))
        for job in order:
            trains = [t for t, g in zip(self.train, groups, strict=True) if any(r.out == job.run for r in g)]
            solve = solves.get(job.n_objects)
            after = (*trains, *([solve] if solve else []))
            scenes = _result_of(solve)
            self.rollout.append(Task(stage, _rollout, lambda job=job, scenes=scenes: (job, scenes()), after,
                                     current=_rollout_there))  # fmt: skip
            for task in trains:
                if task not in self.first:
                    self.first.append(task)
        self.first += list(solves.values())

        self.worlds: list[Task] = []  # unseen worlds: data, evaluations, scenes, rollouts
        self.world_data_tasks: list[Task] = []  # the first of them: each world's data
        self.world_paths: dict[str, str] = {}  # world name -> its dataset
        self.reference: list[Task] = []  # the decision tree, once the data it reads is there
        # Last in the order, so they fill the workers' idle time instead of a stage of their
        # own after the rest: the learning curve's data, training and scoring, and the plans
        # against the shortest (after the rolled-out run's training).
        self.curve: list[Task] = []
        self.curve_points: list[tuple[str, str, int, int]] = []
        if cfg.curve_models and cfg.curve_graphs:
            self._plan_curve(cfg)
        self.optimal: list[Task] = []
        if cfg.optimal_objects or cfg.strategy_objects:
            run = f"{cfg.out}/train/{cfg.rollout_model}_s0"
            trains = [t for t, g in zip(self.train, groups, strict=True) if any(r.out == run for r in g)]
            self.optimal.append(
                Task("plans against the shortest", _optimality, _constant(cfg), tuple(trains))
            )
        if cfg.world_variants:
            self._plan_worlds(cfg, groups)
        if cfg.reference_depth:
            job = lambda: (cfg, train_data, self.eval_data(), self.world_data())  # noqa: E731
            self.reference.append(
                Task(
                    "rule-based reference",
                    fit_and_score,
                    job,
                    (*self.generate, *self.world_data_tasks),
                    current=reference_done,
                )  # fmt: skip
            )

    def _plan_worlds(self, cfg: ReproduceConfig, groups: list[list[TrainConfig]]) -> None:
        """Per world: its data and label measure, then each model's first seed scored there
        and rolled out on scenes the expert solves once; a model refused there gets no job."""
        from pantry.reproduce.worlds import evaluation_config, rollout_config, world_dataset, worlds

        chosen = [
            (t, run) for t, group in zip(self.train, groups) for run in group if run.seed == cfg.seeds[0]
        ]
        jobs: list[Task] = []
        training: Task | None = None  # the training world's data: each variant is measured against it
        for name, world in worlds(cfg).items():
            gen = world_dataset(cfg, name, world)
            self.world_paths[name] = gen.out
            if training is None:
                data = training = Task(
                    "unseen worlds: data", _generated, _constant(gen), current=_generated_there
                )
                training_out = gen.out
            else:
                job = _constant((cfg, name, gen, training_out))
                data = Task("unseen worlds: data", _world_data, job, (training,), current=_world_data_there)
            self.world_data_tasks.append(data)
            served = []
            for trained, run in chosen:
                try:
                    run.model.check_world(world, "", "")
                except PantryError:
                    continue  # refused by the rule of every stage; the report says so
                served.append((trained, rollout_config(cfg, name, world, run.out)))
                job = _constant(evaluation_config(cfg, name, run.out, gen.out))
                jobs.append(Task("unseen worlds: evaluate", evaluate_run, job, (trained, data),
                                 current=previous_evaluation))  # fmt: skip
            todo = [job for _, job in served if _rollout_done(job) is None]
            solve = Task("unseen worlds: rollout", _solve_scenes, _constant(todo[0])) if todo else None
            jobs += [solve] if solve else []
            for trained, job in served:
                scenes = _result_of(solve)
                jobs.append(Task("unseen worlds: rollout", _rollout, lambda job=job, scenes=scenes: (job, scenes()),
                                 (trained, *([solve] if solve else [])), current=_rollout_there))  # fmt: skip
        self.worlds = self.world_data_tasks + jobs

    def _plan_curve(self, cfg: ReproduceConfig) -> None:
        plan = curve_plan(cfg)
        self.curve_points = plan.points
        stage = "learning curve"
        data: dict[tuple[str, ...], Task] = {}
        jobs: list[Task] = []
        for run, gens in zip(plan.runs, plan.data, strict=True):
            key = tuple(g.out for g in gens)
            if key not in data:
                data[key] = Task(stage, _generated_all, _constant(gens), current=_generated_all_there)
            train = Task(stage, _train_many, _constant([run]), (data[key],), current=_trained)
            scored = Task(stage, evaluate_run, self._curve_evaluation(cfg, run), (train, *self.generate),
                          current=previous_evaluation)  # fmt: skip
            jobs += [train, scored]
        self.curve = [*data.values(), *jobs]

    def _curve_evaluation(self, cfg: ReproduceConfig, run: TrainConfig) -> Callable[[], EvaluateConfig]:
        def job() -> EvaluateConfig:
            chosen = [p for p in self.eval_data() if _count_of(p) in cfg.curve_objects]
            return dataclasses.replace(self.evaluation, run=run.out, out=f"{run.out}/eval", data=chosen)

        return job

    def world_data(self) -> dict[str, str]:
        """The world datasets' paths (by world name), once generated; {} without variants."""
        return dict(self.world_paths)

    def _evaluation(self, run: TrainConfig) -> Callable[[], EvaluateConfig]:
        return lambda: dataclasses.replace(
            self.evaluation, run=run.out, out=f"{run.out}/eval", data=list(self.eval_data())
        )

    def eval_data(self) -> list[str]:
        """The evaluation datasets' paths (once they are generated)."""
        if self._eval_data is None:
            self._eval_data = evaluation_datasets(self.evaluation, self.train_data)
        return self._eval_data

    def tasks(self) -> list[Task]:
        rest = [t for t in self.train if t not in self.first]
        return [
            *self.first,
            *self.rollout,
            *rest,
            *self.generate,
            *self.evaluate,
            *self.worlds,
            *self.reference,
            *self.optimal,
            *self.curve,
        ]


def _generated(gen: GenerateConfig) -> str:
    ensure_dataset(gen)
    return gen.out


def _generated_there(gen: GenerateConfig) -> str | None:
    from pantry.dataset import dataset_is_current

    return gen.out if dataset_is_current(gen) else None


def _world_data(job: tuple) -> str:
    """Generate one world's dataset and measure how its labels change (pantry.reproduce.worlds)."""
    from pantry.reproduce.worlds import labels_done, write_labels

    cfg, name, gen, training = job
    ensure_dataset(gen)
    if labels_done(cfg, name, gen.out, training) is None:
        write_labels(cfg, name, gen.out, training)
    return gen.out


def _world_data_there(job: tuple) -> str | None:
    from pantry.dataset import dataset_is_current
    from pantry.reproduce.worlds import labels_done

    cfg, name, gen, training = job
    if dataset_is_current(gen) and labels_done(cfg, name, gen.out, training) is not None:
        return gen.out
    return None


def _constant(value: object) -> Callable[[], object]:
    return lambda: value


def _result_of(task: Task | None) -> Callable[[], object]:
    return lambda: None if task is None else task.result


def _run_stages(
    cfg: ReproduceConfig,
    log: Log,
    workers: Workers,
    evaluation: EvaluateConfig,
    train_data: list[str],
    stage_seconds: dict[str, float],
    eval_data: list[str] | None = None,
) -> tuple[list[str], list[TrainConfig], list[tuple[TrainConfig, dict]]]:
    runs = train_configs(cfg, train_data)
    # Seeds of one model stack in one job; mixed object counts train alone anyway, so there
    # each run is a job of its own and the workers share them out evenly.
    groups = [[r] for r in runs] if len(cfg.train_objects) > 1 else runs_by_model(runs)
    rollouts = rollout_configs(cfg)
    plan = _Plan(cfg, evaluation, train_data, groups, rollouts, eval_data)
    workers.run(plan.tasks(), log)
    eval_data = plan.eval_data()
    trained = [task.result for task in plan.train]
    per_model: dict[str, list[float]] = {}  # s per epoch of the runs trained now
    cpu: dict[str, list[float]] = {}  # and their CPU seconds per run
    for group, finals in zip(groups, trained, strict=True):
        for run, final in zip(group, finals, strict=True):
            if final.get("seconds_per_epoch") is not None:
                per_model.setdefault(_variant(run.out), []).append(final["seconds_per_epoch"])
            if final.get("cpu_seconds") is not None:
                cpu.setdefault(_variant(run.out), []).append(final["cpu_seconds"])
    for model, seconds in per_model.items():
        log(f"[train {model}, per epoch] {sum(seconds) / len(seconds):.1f} s")
    for model, seconds in cpu.items():
        log(f"[train {model}, CPU per run] {sum(seconds) / len(seconds):.1f} s")

    if cfg.sim_objects:  # profile=sim: the loop with camera, perception and the arm in PyBullet
        from pantry.reproduce.sim import sim_configs, sim_done, sim_rollout

        sims = sim_configs(cfg)
        _timed(f"simulate {len(sims)} configs", log, lambda: workers.map(sim_rollout, sims, sim_done))

    if plan.curve_points:
        write_curve(cfg, plan.curve_points)

    # wall time per stage, for the report's beyond-the-paper section (not a reproducible artifact)
    write_text(Path(cfg.out) / STAGE_SECONDS, json.dumps(stage_seconds, indent=2) + "\n")
    report_dir = Path(cfg.out) / "report"
    stamp = Path(cfg.out) / keys.REPORT_INPUTS

    def report() -> None:
        inputs = _report_inputs(Path(cfg.out))
        if (report_dir / keys.REPORT_FILE).is_file() and stamp.is_file() and stamp.read_text() == inputs:
            return  # nothing it reads changed since it was written
        from pantry.report import write_report  # the last stage: imports everything above it

        write_report(Path(cfg.out), report_dir)
        write_text(stamp, inputs)

    workers.close()  # nothing left for them; with this process's one thread the report can fork
    _timed("report", log, report)
    by_run = {
        run.out: final
        for group, finals in zip(groups, trained, strict=True)
        for run, final in zip(group, finals, strict=True)
    }
    return eval_data, runs, [(run, by_run[run.out]) for run in runs_in_model_order(runs)]


def runs_in_model_order(runs: list[TrainConfig]) -> list[TrainConfig]:
    return [run for group in runs_by_model(runs) for run in group]


def summarise_finals(finals: Iterable[dict]) -> dict[str, list[float]]:
    by_model: dict[str, list[float]] = {}
    for final in finals:
        by_model.setdefault(final["model"], []).append(final["test_accuracy"])
    return by_model
