"""Evaluation: the same seeded scenes of every task-condition under several methods, one JSON line per finished
episode, in local worker processes or as Ray tasks.

Methods (`METHODS`):
    base          the policy's first proposal alone (N = 1, M = 0, no PRM), as the paper executes the base policy.
    rover_dg      RoVer, direction-guided expansion (Algorithm 1), N proposals + M cone expansions, PRM argmax.
    rover_random  RoVer with Gaussian expansion N(0, sigma^2 I6) at the same N, M, PRM argmax.
    oracle        the candidate nearest (6-D pose) to the scripted expert's action among the N proposals + M
                  Gaussian expansions: an upper bound on what any verifier could buy (`verifiers/reference.py`).
    consensus     the candidate nearest to the mean of the N proposals, same candidate set, no verifier.
All but base run through the same PrmSystem -> RoVerSelector -> `rover_select` path; oracle and consensus are
verifiers too (`verifiers/reference.py`, built by `load_verifier`), so the candidates come from one code path.

Compute sweep: `K` (candidates per tick) sets N = K // 4 proposals and M = K - N expansions (N:M = 1:3, so K = 32
is the default N = 8, M = 24); K must be a multiple of 4. Without K, (N, M) is used as given. `base` does not
depend on K and runs once per scene.

Each episode is one job (a worker process or a Ray task) that builds its own diagram from the settings and the
scene seed, with one torch thread; the worker processes are replaced by fresh ones after every workers x
`EPISODES_PER_WORKER` episodes (`--episodes-per-worker`). Resumable: `results.jsonl` gets one whole fsynced line per finished episode, a
rerun skips every (task, condition, method, N, M, seed) already there (a torn last line is rerun), and a rerun
whose settings differ from `config.json` (anything but the lists that only add cells: tasks, methods, K, N/M,
episodes) is refused.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

from rover_drake.verifiers.consensus_prior import prior_arg

METHODS = ("base", "rover_random", "rover_dg", "oracle", "consensus")
PRM_METHODS = ("rover_dg", "rover_random")  # the ones that score with the PRM (and get ranking statistics)
# config fields that only add or drop cells (rows are keyed by them), so a rerun may change them
GROWABLE = ("tasks", "methods", "K", "N", "M", "episodes")
# keys added to EvalConfig later, and what a results folder written before them ran with: every PRM scored in
# fp32, as trained, candidates by their first action, the DP's U-Net in PyTorch's conv layers
DEFAULTS_OF_NEWER_KEYS = {"dtype": "fp32", "chunk_score_steps": 1, "prm_score": None, "dp_time_major": False,
                          "consensus_prior": 0.0}
# keys EvalConfig renamed, old name -> new: an old folder's config.json is read under the new names
RENAMED_KEYS = {"prm": "verifier"}
RENAMED_RESOLVED_KEYS = {"prm": "verifier", "prm_sha256": "verifier_sha256"}


def upgrade_config(old: dict) -> dict:
    """A config.json as written by any version, under today's key names (`RENAMED_KEYS`). An old `"prm": null`
    ran the shipped PRM, the default then, so it reads as `"verifier": "prm"` (the default is now the locator)."""
    new = {RENAMED_KEYS.get(k, k): v for k, v in old.items()}
    if "prm" in old and "verifier" not in old and old["prm"] is None:
        new["verifier"] = "prm"
    if isinstance(new.get("resolved"), dict):
        new["resolved"] = {RENAMED_RESOLVED_KEYS.get(k, k): v for k, v in new["resolved"].items()}
    return new


def k_to_nm(K: int) -> tuple[int, int]:
    """(N, M) of a candidate budget K = N + M at the fixed ratio N:M = 1:3 (K = 32 -> N = 8, M = 24)."""
    if int(K) != K or K < 4 or K % 4:
        raise ValueError(f"K must be a multiple of 4 (N = K / 4 proposals, M = K - N expansions), got {K!r}")
    n = int(K) // 4
    return n, int(K) - n


def parse_cells(names) -> tuple[str, ...]:
    """Task or task/condition names -> "task/condition" strings, in order, without repeats. A bare task name
    means all of its conditions; no names means all seven task-conditions (`rover_drake.tasks.task_conditions`)."""
    from rover_drake.tasks import get_task, task_conditions

    if not names:
        return tuple(f"{t}/{c}" for t, c in task_conditions())
    out: list[str] = []
    for name in names:
        task_name, _, cond = str(name).partition("/")
        task = get_task(task_name)
        conds = [cond] if cond else list(task.conditions)
        for c in conds:
            task.check_condition(c)
            if f"{task_name}/{c}" not in out:
                out.append(f"{task_name}/{c}")
    return tuple(out)


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate (JSON-ready; `config.json` records it with the resolved choices).

    tasks: "task/condition" cells (see `parse_cells`; () = all seven). seeds, seed_offset, episodes: episode i
    of every cell and method uses scene seed `rover_drake.tasks.seeds.seeds(seeds, episodes, seed_offset)[i]`.
    K: candidate budgets (see `k_to_nm`); () uses (N, M). policy: "dp" | "scripted" (None: dp where its
    checkpoint exists). verifier: what the rover_* methods rank by, a spec of `verifiers.factory.load_verifier` (a
    PRM's or a locator's checkpoint folder, "prm", "consensus", "oracle"; None: the default, the shipped locator).
    """

    tasks: tuple = ()
    methods: tuple = METHODS
    K: tuple = ()
    N: int = 8
    M: int = 24
    seeds: str = "eval"
    seed_offset: int = 0
    episodes: int = 10
    policy: str | None = None
    policy_checkpoint: str | None = None
    action_steps: int | None = None  # the DP's executed chunk length Ta; None: its checkpoint's n_action_steps
    dp_time_major: bool = True  # the DP's U-Net in time-major form; False: PyTorch's conv layers (LoopSettings)
    pose_noise: float = 0.3
    alpha_deg: float = 30.0
    chunk_score_steps: int = 1  # TtsConfig.chunk_score_steps: chunk steps a candidate is judged by (1: first only)
    expansion_sigma: float | None = None  # None: the verifier checkpoint's sigma_base
    verifier: str | None = None
    max_steps: int | None = None
    prm_score: str | None = None  # what the PRM ranks by: None as trained, "head" the reward head alone
    consensus_prior: float | str = 0.0  # rover_* rank by the PRM under this consensus prior: a weight or a
    # prior file (LoopSettings)
    dtype: str = "auto"  # the PRM's scoring dtype: auto = bf16 only where native (rover_drake/precision.py)

    def __post_init__(self) -> None:
        from rover_drake.fields import check_fields
        from rover_drake.precision import check_dtype_name
        from rover_drake.rollout.settings import POLICIES, default_policy_kind

        check_fields(self)  # types first: "EvalConfig.episodes must be an integer, got 'ten'"
        check_dtype_name(self.dtype)
        from rover_drake.tasks.seeds import seeds

        object.__setattr__(self, "tasks", parse_cells(self.tasks))
        object.__setattr__(self, "methods", tuple(self.methods))
        object.__setattr__(self, "K", tuple(int(k) for k in self.K))
        for m in self.methods:
            if m not in METHODS:
                raise ValueError(f"unknown method {m!r}; expected some of {METHODS}")
        if not self.methods:
            raise ValueError("no methods to evaluate")
        for k in self.K:
            k_to_nm(k)
        from rover_drake.fields import require

        label = "EvalConfig"
        if not self.K:
            require(self.N >= 1, label, "N", self.N, "an integer >= 1 (policy proposals per tick)")
            require(self.M >= 0, label, "M", self.M, "an integer >= 0 (expansions per tick)")
        require(self.episodes >= 1, label, "episodes", self.episodes, "an integer >= 1")
        require(self.seed_offset >= 0, label, "seed_offset", self.seed_offset, "an integer >= 0")
        require(self.max_steps is None or self.max_steps >= 1, label, "max_steps", self.max_steps,
                "null (the task's time limit) or an integer >= 1")
        require(math.isfinite(self.pose_noise) and self.pose_noise >= 0, label, "pose_noise", self.pose_noise,
                "a finite number >= 0 (normalized action units)")
        require(math.isfinite(self.alpha_deg) and 0 <= self.alpha_deg <= 180, label, "alpha_deg", self.alpha_deg,
                "an angle in [0, 180] degrees")
        require(self.expansion_sigma is None or (math.isfinite(self.expansion_sigma) and self.expansion_sigma >= 0),
                label, "expansion_sigma", self.expansion_sigma, "null (the PRM's sigma_base) or a finite number >= 0")
        try:
            seeds(self.seeds, self.episodes, self.seed_offset)  # a known range, not run past its end
        except ValueError as exc:
            raise ValueError(f"EvalConfig.seeds / episodes / seed_offset ({self.seeds!r}, {self.episodes}, "
                             f"{self.seed_offset}): {exc}") from exc
        if self.policy is None:
            object.__setattr__(self, "policy", default_policy_kind())
        if self.policy not in POLICIES:
            raise ValueError(f"unknown policy {self.policy!r}; expected one of {POLICIES}")
        if self.policy != "dp":  # no U-Net to run: recorded as the folders written before the key
            object.__setattr__(self, "dp_time_major", False)
        from rover_drake.verifiers.prm.configuration_prm import check_score_form
        from rover_drake.tts import TtsConfig

        check_score_form(self.prm_score)
        from rover_drake.verifiers.consensus_prior import check_prior_spec

        object.__setattr__(self, "consensus_prior", check_prior_spec(self.consensus_prior))
        TtsConfig(chunk_score_steps=self.chunk_score_steps)  # its checks, before any worker starts
        if self.action_steps is not None and (self.policy != "dp" or int(self.action_steps) < 1):
            raise ValueError(f"action_steps (Ta) needs policy 'dp' and an integer >= 1, got "
                             f"{self.action_steps!r} with policy {self.policy!r}")

    @property
    def budgets(self) -> list[tuple[int, int]]:
        """The (N, M) pairs the RoVer-style methods run at."""
        return [k_to_nm(k) for k in self.K] if self.K else [(int(self.N), int(self.M))]

    @property
    def seed_list(self) -> list[int]:
        from rover_drake.tasks.seeds import seeds

        return seeds(self.seeds, self.episodes, self.seed_offset)


def episode_keys(config: EvalConfig) -> list[tuple]:
    """(task, condition, method, N, M, seed) of every episode; every method sees the same scene seeds. Ordered
    seed-major, so that an interrupted run has covered every cell and method about equally."""
    keys = []
    for seed in config.seed_list:
        for cell in config.tasks:
            task, cond = cell.split("/")
            for method in config.methods:
                for n, m in ([(1, 0)] if method == "base" else config.budgets):
                    keys.append((task, cond, method, n, m, seed))
    return keys


def row_key(row: dict) -> tuple:
    return (row["task"], row["condition"], row["method"], int(row["N"]), int(row["M"]), int(row["seed"]))


def load_results(path: Path) -> list[dict]:
    """The finished episodes in `path`; a torn line (an interrupted write) is skipped, so it is rerun. Rows written
    before a key was renamed are read under the new name (`RENAMED_KEYS`)."""
    rows = []
    path = Path(path)
    if not path.is_file():
        return rows
    with path.open() as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict) and "seed" in row:
                rows.append({RENAMED_KEYS.get(k, k): v for k, v in row.items()} if row.keys().isdisjoint(
                    RENAMED_KEYS.values()) else row)
    return rows


@functools.lru_cache(maxsize=4)
def _verifier_for(spec: str | None, dtype: str = "auto", score: str | None = None,
                  consensus_prior: float | str = 0.0, task: str | None = None, num_proposals: int | None = None):
    """One loaded verifier per spec, dtype, score form, prior, task and process (it keeps no episode state);
    `task` is None for a verifier not bound to one (a PRM alone reads the task from the words)."""
    from rover_drake.verifiers.factory import load_verifier

    return load_verifier(spec, task=task, dtype=dtype, score_form=score, consensus_prior=consensus_prior,
                         num_proposals=num_proposals)


def prm_facts(config: EvalConfig) -> tuple[float, str, str | None]:
    """(the expansion scale every expanding method uses, which verifier, the SHA-256 of its weights file or
    None), read from the checkpoint without loading weights (the parent of forked workers stays torch-free). The
    scale is the given one, else the checkpoint's sigma_base, so that oracle and consensus expand exactly like
    rover_random. The hash keeps a results folder from mixing rows of two verifiers that share a path (a shipped
    checkpoint replaced between runs)."""
    from rover_drake.checkpoints import CONFIG_NAME, WEIGHTS_NAME, weights_sha256
    from rover_drake.verifiers.factory import describe_spec

    folder, note = describe_spec(config.verifier)
    sigma_base, sha = 0.1, None
    if folder is not None:
        sigma_base = float(json.loads((folder / CONFIG_NAME).read_text()).get("sigma_base", 0.1))
        if (folder / WEIGHTS_NAME).is_file():
            sha = weights_sha256(folder)
    sigma = float(config.expansion_sigma) if config.expansion_sigma is not None else sigma_base
    return sigma, note, sha


def policy_sha256(config: EvalConfig) -> str | None:
    """The SHA-256 of the Diffusion Policy's weights file (the given checkpoint or the shipped one), None for the
    scripted policy or a missing checkpoint. It, not the folder's path, says whether two runs used the same DP: a
    clone elsewhere, or the shipped folder named by path or left to the default, is the same policy."""
    from rover_drake.checkpoints import WEIGHTS_NAME, weights_sha256
    from rover_drake.rollout.settings import dp_checkpoint

    if config.policy != "dp":
        return None
    folder = Path(config.policy_checkpoint) if config.policy_checkpoint else dp_checkpoint()
    return weights_sha256(folder) if folder is not None and (folder / WEIGHTS_NAME).is_file() else None


def loop_settings(cfg: EvalConfig, method: str, task: str, condition: str, N: int, M: int, sigma: float):
    """The LoopSettings of one method on one task-condition at budget (N, M)."""
    from rover_drake.rollout.settings import LoopSettings

    common = dict(task=task, condition=condition, policy=cfg.policy, policy_checkpoint=cfg.policy_checkpoint,
                  action_steps=cfg.action_steps, dp_time_major=cfg.dp_time_major, pose_noise=cfg.pose_noise,
                  alpha_deg=cfg.alpha_deg, expansion_sigma=sigma)
    if method == "base":
        return LoopSettings(**common, rover=False, N=1, M=0)
    return LoopSettings(**common, rover=True, N=N, M=M, mode="dg" if method == "rover_dg" else "random",
                        verifier=cfg.verifier, privileged=True, prm_dtype=cfg.dtype,
                        chunk_score_steps=cfg.chunk_score_steps,
                        prm_score=cfg.prm_score if method in PRM_METHODS else None,
                        consensus_prior=cfg.consensus_prior if method in PRM_METHODS else 0.0)


def _scorer(cfg: EvalConfig, method: str, task: str, N: int):
    """(the verifier of a method, a note saying which): the configured one for rover_*, the reference scorer of
    oracle and consensus, none for base."""
    from rover_drake.verifiers.factory import bound_to, load_verifier

    if method in PRM_METHODS:
        bound = bound_to(cfg.verifier, cfg.consensus_prior)
        return _verifier_for(cfg.verifier, cfg.dtype, cfg.prm_score, cfg.consensus_prior,
                             task if "task" in bound else None, N if "num_proposals" in bound else None)
    if method in ("oracle", "consensus"):
        return load_verifier(method, task=task, num_proposals=N)
    return None, "none"


def run_one(config_dict: dict, key: tuple, sigma: float, video: str | None = None) -> dict:
    """One episode in this process (the worker and Ray task entry point). Returns its result row; `video`
    also writes both cameras to that MP4."""
    import torch

    torch.set_num_threads(1)  # one job per core
    from rover_drake.eval.ranking import RankingRecorder
    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import make_loop
    from rover_drake.rollout.soak import rss_mb
    from rover_drake.rollout.video import CameraRecorder, write_video

    cfg = EvalConfig(**config_dict)
    task, cond, method, N, M, seed = key
    scorer, verifier_note = _scorer(cfg, method, task, N)
    loop, notes = make_loop(loop_settings(cfg, method, task, cond, N, M, sigma), scene_seed=seed, verifier=scorer)
    ranking = RankingRecorder(loop.task) if method in PRM_METHODS else None
    camera = CameraRecorder() if video else None
    hooks = [h for h in (ranking, camera) if h is not None]

    def on_tick(k, lp, context):
        for h in hooks:
            h(k, lp, context)

    result = run_episode(loop, seed=seed, max_steps=cfg.max_steps, on_tick=on_tick if hooks else None)
    if camera is not None:
        write_video(video, camera.frames, fps=1.0 / loop.control_period)
    row = result.as_dict()
    row.update({"task": task, "condition": cond, "method": method, "policy": cfg.policy, "N": int(N), "M": int(M),
                "seed": int(seed), "verifier": verifier_note, "policy_note": notes["policy"],
                "worker_pid": os.getpid(), "worker_rss_mb": round(rss_mb(), 1)})  # flat per pid over a run
    if ranking is not None:
        row["ranking"] = ranking.summary()
    return row


EPISODES_PER_WORKER = 20  # about this many episodes per worker process (or Ray worker) before a fresh one


def check_episodes_per_worker(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"episodes_per_worker must be an integer >= 1 (episodes before a worker process is "
                         f"replaced), got {value!r}")
    return value


def _run_local(cfg_dict, todo, sigma, workers, record, per_worker: int = EPISODES_PER_WORKER) -> None:
    """The episodes in this process (workers <= 1) or in `workers` processes, replaced by fresh ones after every
    `workers` x `per_worker` episodes, so that whatever an episode leaves behind (allocator fragmentation, caches)
    cannot pile up over a long run.

    Fresh processes come from a new pool per batch, not from `max_tasks_per_child` (Python >= 3.11): up to at least
    3.14 that option deadlocks once a worker exits at its limit with tasks still queued (CPython gh-115634)."""
    if workers <= 1:
        for key in todo:
            record(run_one(cfg_dict, key, sigma))
        return
    batch = workers * per_worker
    for start in range(0, len(todo), batch):
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_one, cfg_dict, key, sigma) for key in todo[start:start + batch]]
            for fut in as_completed(futures):
                record(fut.result())


def _run_ray(cfg_dict, todo, sigma, workers, record, per_worker: int = EPISODES_PER_WORKER) -> None:
    """The same episodes as Ray tasks (one CPU each; a Ray worker is replaced after `per_worker` of them).
    Connects to the cluster of RAY_ADDRESS, or to a Ray already initialized in this process; else starts a local
    one with `workers` CPUs and stops it after."""
    import ray

    started = False
    if not ray.is_initialized():
        if os.environ.get("RAY_ADDRESS"):
            ray.init()  # reads RAY_ADDRESS
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=1, max_calls=per_worker)(run_one)
        cfg_ref = ray.put(cfg_dict)
        pending = [task.remote(cfg_ref, key, sigma) for key in todo]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                record(ray.get(ref))  # streamed: each finished episode is written as it arrives
    finally:
        if started:
            ray.shutdown()


def evaluate(config: EvalConfig, out_dir: str | Path, workers: int = 1, backend: str = "local",
             progress: bool = True, videos: bool = False,
             episodes_per_worker: int = EPISODES_PER_WORKER) -> list[dict]:
    """Runs every episode of `config` not yet in `out_dir/results.jsonl` and returns the config's rows.

    backend: "local" (`workers` processes; 1 runs in this process) or "ray". Writes `config.json` (refusing a
    different setting), then `summary.json`, `report.md`, `ranking.json` and the plots (`eval/report.py`); with
    `videos`, one MP4 per method of a seed where the methods' outcomes differ (`write_videos`).
    `episodes_per_worker`: episodes before a worker process (or Ray worker) is replaced by a fresh one.
    """
    from tqdm import tqdm

    from rover_drake.eval.report import write_report

    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    check_episodes_per_worker(episodes_per_worker)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg_dict = json.loads(json.dumps(asdict(config)))
    sigma, verifier_note, verifier_sha = prm_facts(config)
    dp_sha = policy_sha256(config)
    record_cfg = {**cfg_dict, "resolved": {"expansion_sigma": sigma, "budgets": config.budgets,
                                           "verifier_sha256": verifier_sha, "policy_sha256": dp_sha,
                                           "seed_list": [config.seed_list[0], config.seed_list[-1]],
                                           "K_rule": "N = K // 4, M = K - N", "verifier": verifier_note,
                                           "oracle_consensus_expansion": "random (Gaussian), same sigma"}}
    cfg_path = out / "config.json"
    if cfg_path.is_file():
        old = upgrade_config(json.loads(cfg_path.read_text()))
        old_dp_sha = old.get("resolved", {}).get("policy_sha256")  # folders written before it have none
        # with both hashes known, the weights say whether the DP is the same, whatever path named it
        by_hash = ("policy_checkpoint",) if old_dp_sha is not None and dp_sha is not None else ()
        changed = sorted(k for k in set(old) | set(record_cfg)
                         if k not in GROWABLE + ("resolved",) + by_hash
                         and old.get(k, DEFAULTS_OF_NEWER_KEYS.get(k)) != record_cfg.get(k))
        if by_hash and old_dp_sha != dp_sha:
            changed.append("resolved.policy_sha256 (the Diffusion Policy's weights)")
        old_sigma = old.get("resolved", {}).get("expansion_sigma")
        if old_sigma is not None and old_sigma != sigma:
            changed.append("resolved.expansion_sigma")
        old_sha = old.get("resolved", {}).get("verifier_sha256")  # folders written before the hash was kept have none
        if old_sha is not None and old_sha != verifier_sha and set(config.methods) & set(PRM_METHODS):
            changed.append("resolved.verifier_sha256 (the verifier's weights)")
        if changed:
            raise ValueError(f"{out} holds results of another setting ({changed} differ); use a new --out folder")
    cfg_path.write_text(json.dumps(record_cfg, indent=2))
    results_path = out / "results.jsonl"
    keys = episode_keys(config)
    wanted = set(keys)
    rows = [r for r in load_results(results_path) if row_key(r) in wanted]
    done = {row_key(r) for r in rows}
    todo = [k for k in keys if k not in done]
    bar = tqdm(total=len(todo), desc="eval", unit="ep", disable=not progress)
    # a torn last line (a killed run) must not glue onto the next record
    needs_newline = results_path.is_file() and results_path.stat().st_size > 0 and \
        not results_path.read_bytes().endswith(b"\n")
    with results_path.open("a") as f:
        if needs_newline:
            f.write("\n")

        def record(row: dict) -> None:
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
            rows.append(row)
            bar.update(1)
            bar.set_postfix_str(f"{row['method']} {row['task']}/{row['condition']} K={row['N'] + row['M']} "
                                f"seed {row['seed']}: {'ok' if row['success'] else 'fail'}")

        (_run_ray if backend == "ray" else _run_local)(cfg_dict, todo, sigma, workers, record, episodes_per_worker)
    bar.close()
    write_report(rows, out, methods=config.methods)
    if videos:
        write_videos(config, rows, out, sigma)
    return rows


def video_seed_candidates(rows: list[dict], budget: tuple[int, int]) -> list[tuple]:
    """Every (task, condition, seed) where the methods' outcomes differ at `budget` (base at its own), those where
    rover_dg succeeds and base fails first, then in the rows' order."""
    groups: dict[tuple, dict] = {}
    for r in rows:
        if r["method"] == "base" or (int(r["N"]), int(r["M"])) == tuple(budget):
            groups.setdefault((r["task"], r["condition"], int(r["seed"])), {})[r["method"]] = bool(r["success"])
    differing = [k for k, v in groups.items() if len(set(v.values())) > 1]
    best = [k for k in differing if groups[k].get("rover_dg") and groups[k].get("base") is False]
    return best + [k for k in differing if k not in best]


def write_videos(config: EvalConfig, rows: list[dict], out: Path, sigma: float, tries: int = 3) -> dict:
    """Reruns one seed where the methods differ (at the largest budget), once per method, recording both
    cameras into `video_<method>.mp4`; `videos.json` says which seed and whether each rerun reproduced its row.

    A rerun can flip an outcome recorded on another CPU (trajectories near contacts are chaotic), and then the
    videos would not show the difference the rows claim: up to `tries` candidate seeds are rerun, in
    `video_seed_candidates`' order, until every method reproduces its row; the seeds passed over are listed."""
    budget = max(config.budgets, key=lambda b: b[0] + b[1])
    Path(out).mkdir(parents=True, exist_ok=True)
    candidates = video_seed_candidates(rows, budget)[:max(1, int(tries))]
    info: dict = {"budget": list(budget)}
    if not candidates:
        info["note"] = "no seed where the methods' outcomes differ; no videos written"
    cfg_dict = json.loads(json.dumps(asdict(config)))
    for k, pick in enumerate(candidates):
        task, cond, seed = pick
        info.update(task=task, condition=cond, seed=seed, videos={})
        by_method = {r["method"]: r for r in rows if (r["task"], r["condition"], int(r["seed"])) == pick
                     and (r["method"] == "base" or (int(r["N"]), int(r["M"])) == tuple(budget))}
        for method in config.methods:
            n, m = (1, 0) if method == "base" else budget
            path = Path(out) / f"video_{method}.mp4"
            again = run_one(cfg_dict, (task, cond, method, n, m, seed), sigma, video=str(path))
            recorded = by_method.get(method, {}).get("success")
            info["videos"][method] = {"file": path.name, "success": again["success"],
                                      "reproduces_row": recorded is None or recorded == again["success"]}
        flipped = [mt for mt, v in info["videos"].items() if not v["reproduces_row"]]
        if not flipped:
            break
        if k + 1 < len(candidates):
            info.setdefault("passed_over", []).append({"task": task, "condition": cond, "seed": seed,
                                                       "flipped_on_rerun": flipped})
        else:
            info["note"] = f"no candidate seed of the {len(candidates)} tried reproduced every row; these videos " \
                           f"are of the last one"
    (Path(out) / "videos.json").write_text(json.dumps(info, indent=2))
    return info


def add_arguments(p) -> None:
    from rover_drake.verifiers.prm.configuration_prm import REWARD_FORMS

    p.add_argument("--tasks", nargs="+", default=None,
                   help="task or task/condition names (default: all seven task-conditions)")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    p.add_argument("--K", type=int, nargs="+", default=None,
                   help="candidate budgets for a compute sweep (multiples of 4): N = K/4 proposals, M = K - N "
                        "expansions (K=32: N=8, M=24); without --K, --N and --M are used")
    p.add_argument("--N", type=int, default=8, help="policy proposals per tick (without --K)")
    p.add_argument("--M", type=int, default=24, help="expansions per tick (without --K)")
    p.add_argument("--seeds", default="eval", help="named scene-seed range: train, val or eval")
    p.add_argument("--seed-offset", type=int, default=0, help="skip this many seeds of the range")
    p.add_argument("--episodes", type=int, default=10, help="episodes per task-condition, method and K")
    p.add_argument("--policy", choices=("dp", "scripted"), default=None,
                   help="base policy (default: dp where models/checkpoints/dp exists, else scripted)")
    p.add_argument("--policy-checkpoint", default=None, help="a Diffusion Policy checkpoint folder (--policy dp)")
    p.add_argument("--action-steps", type=int, default=None,
                   help="the Diffusion Policy's executed chunk length Ta (default: its checkpoint's n_action_steps)")
    p.add_argument("--dp-time-major", action=argparse.BooleanOptionalAction, default=True,
                   help="the Diffusion Policy's U-Net in its time-major form (default); --no-dp-time-major: "
                        "PyTorch's conv layers (the same function, a different summation order)")
    p.add_argument("--alpha", type=float, default=30.0, help="cone half-angle, degrees")
    p.add_argument("--chunk-score-steps", type=int, default=1,
                   help="judge a chunk's candidates by the mean PRM reward over this many of its steps, all at the "
                        "tick's observation (default 1: the first action, as in the paper)")
    p.add_argument("--expansion-sigma", type=float, default=None,
                   help="test-time expansion scale (default: the PRM checkpoint's sigma_base)")
    p.add_argument("--pose-noise", type=float, default=0.3, help="the scripted noisy policy's pose-noise std")
    p.add_argument("--verifier", "--prm", dest="verifier", default=None,
                   help="what the rover_* methods rank by: a checkpoint folder (a PRM's such as "
                        "models/checkpoints/prm_small, or a locator verifier's), prm (the shipped PRM), consensus or "
                        "oracle (default: the shipped locator verifier, models/checkpoints/locator)")
    p.add_argument("--prm-score", choices=REWARD_FORMS, default=None,
                   help="what the PRM ranks by (default: as trained); head: its reward head alone")
    p.add_argument("--consensus-prior", type=prior_arg, default=0.0, metavar="W|FILE",
                   help="rank rover_* candidates by the PRM's reward minus W x |pose - the proposals' mean|^2 / "
                        "(2 tau^2), tau the PRM's own scale (default 0: the PRM alone); FILE: a prior file of "
                        "`rover-drake fit-consensus-prior`, one W per task and pose dimension")
    p.add_argument("--max-steps", type=int, default=None, help="cap on control ticks (default: the time limit)")
    p.add_argument("--dtype", choices=("auto", "fp32", "bf16"), default="auto",
                   help="PRM scoring dtype (auto: bf16 only where the CPU has it natively or on CUDA, else fp32); "
                        "each worker process runs 1 torch thread")
    p.add_argument("--workers", type=int, default=max(1, min(2, os.cpu_count() or 1)),
                   help="local worker processes (with --ray and no RAY_ADDRESS: the local Ray's CPUs)")
    p.add_argument("--episodes-per-worker", type=int, default=EPISODES_PER_WORKER,
                   help="episodes before a worker process (or Ray worker) is replaced by a fresh one")
    p.add_argument("--ray", action="store_true",
                   help="run the episodes as Ray tasks (also when RAY_ADDRESS is set); needs the `dist` extra")
    p.add_argument("--videos", action="store_true",
                   help="after the run, rerun one seed where the methods differ and write video_<method>.mp4")
    p.add_argument("--out", required=True, help="results folder (rerun to resume)")


def config_from_args(args) -> EvalConfig:
    return EvalConfig(tasks=tuple(args.tasks or ()), methods=tuple(args.methods), K=tuple(args.K or ()), N=args.N,
                      M=args.M, seeds=args.seeds, seed_offset=args.seed_offset, episodes=args.episodes,
                      policy=args.policy, policy_checkpoint=args.policy_checkpoint, action_steps=args.action_steps,
                      dp_time_major=args.dp_time_major, pose_noise=args.pose_noise,
                      alpha_deg=args.alpha, chunk_score_steps=args.chunk_score_steps, prm_score=args.prm_score,
                      consensus_prior=args.consensus_prior, expansion_sigma=args.expansion_sigma,
                      verifier=args.verifier, max_steps=args.max_steps, dtype=args.dtype)


def run(args) -> int:
    config = config_from_args(args)
    backend = "ray" if (args.ray or os.environ.get("RAY_ADDRESS")) else "local"
    rows = evaluate(config, args.out, workers=args.workers, backend=backend, videos=args.videos,
                    episodes_per_worker=args.episodes_per_worker)
    print((Path(args.out) / "report.md").read_text())
    return 0 if rows else 1
