"""`rover-drake collect`: record scripted-expert demonstrations in the episode format (rover_drake/data/README.md).

    rover-drake collect --task pick_place --condition seen --episodes 50 --out demos/pick_place_seen --seed 0

Episode i runs scene seed S + i. `--action-noise S` (DART) executes the expert plus N(0, S^2) noise on x, y, z and yaw and
records the clean expert action at each visited state: corrections from states off the expert's path.
`--policy-checkpoint DP` (on-policy, DAgger-style) executes a trained Diffusion Policy's first proposal and records
the expert's action at each state the policy visits; every episode is kept, failed ones too, since the states after
the policy's mistakes are the point (the header says `"executor": "policy"` and names the weights' SHA-256).
With it, `--verifier PRM` (old spelling `--prm-checkpoint`) executes RoVer instead (that DP's proposals, direction-guided expansion, the PRM's
pick; `TtsConfig`'s defaults, K = 32) and the expert labels the states the verifier's own choices lead to
(`"executor": "rover"`, with the PRM's SHA-256): the states a PRM trained on the DP's own episodes has not seen.
With it, `--direct-labels` records the expert's action without its rise-first rule (`"labels": "direct"`): where a
policy hovers low and far from its goal, the expert's own action is a pure rise, which never says where to go.
Each finished episode is renamed into place whole, so an interrupted run leaves only complete episodes, and running
the same command again resumes with the first index not yet done.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from rover_drake.data.writer import done_indices, open_dataset, write_episode, write_rejected


@dataclass
class CollectSummary:
    out: Path
    attempted: int = 0  # episodes run by this call
    kept: int = 0  # episodes written by this call
    skipped: int = 0  # indices already done by an earlier run
    successes: int = 0
    kept_indices: list = field(default_factory=list)


def episode_meta(result, index: int, control_period: float) -> dict:
    """The meta.json of one episode (see format.META_KEYS), from a recorded EpisodeResult."""
    return {
        "index": int(index),
        "task": result.task,
        "condition": result.condition,
        "seed": int(result.seed),
        "instruction": result.instruction,
        "steps": int(result.steps),
        "success": bool(result.success),
        "failed": bool(result.failed),
        "sim_time": float(result.sim_s),
        "control_period": float(control_period),
        "image_size": list(result.image_size) if result.image_size else None,
        "scene": result.scene.to_dict(),
    }


def collect(task: str, condition: str, episodes: int, out: str | Path, seed: int = 0, keep_failed: bool = False,
            scenario=None, progress: bool = True, action_noise: float = 0.0,
            policy_checkpoint: str | Path | None = None, direct_labels: bool = False,
            prm_checkpoint: str | Path | None = None) -> CollectSummary:
    """Run the scripted expert (or, with `policy_checkpoint`, a policy it labels) on seeds seed .. seed + episodes - 1
    and write the episodes into `out`.

    Only successful episodes are kept unless `keep_failed`; a failed one leaves an `episode_i.rejected.json`
    record (success false) so that a resumed run does not redo it. Raises ValueError if `out` holds a dataset
    with another task, condition, seed, image size or action noise.

    `action_noise` > 0: DART demonstrations (`run_expert_episode`); the recorded actions are the clean expert's.
    `policy_checkpoint`: on-policy episodes (`run_policy_episode`) of that Diffusion Policy, expert-labelled, all kept.
    `direct_labels` (with `policy_checkpoint`): label with the expert's `rise_first=False` action.
    `prm_checkpoint` (with `policy_checkpoint`): RoVer with that PRM executes, the expert labels; all kept.
    """
    from rover_drake.station import load_scenario
    from rover_drake.tasks import get_task
    from rover_drake.rollout.episode import run_expert_episode, run_policy_episode

    t = get_task(task)
    t.check_condition(condition)
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if not (isinstance(action_noise, (int, float)) and 0 <= action_noise < float("inf")):
        raise ValueError(f"action_noise must be a finite number >= 0, got {action_noise!r}")
    if policy_checkpoint is not None and action_noise > 0:
        raise ValueError("action_noise and policy_checkpoint exclude each other: the executor is either the noisy "
                         "expert (DART) or the policy (on-policy)")
    if direct_labels and policy_checkpoint is None:
        raise ValueError("direct_labels needs policy_checkpoint: only on-policy episodes record labels at states "
                         "the expert did not choose")
    if prm_checkpoint is not None and policy_checkpoint is None:
        raise ValueError("prm_checkpoint needs policy_checkpoint: RoVer ranks a base policy's proposals, and the "
                         "scripted expert's demonstrations need no verifier")
    if scenario is None:
        scenario = load_scenario()
    for cam in ("overhead", "wrist"):
        if cam not in scenario.cameras:
            raise ValueError(f"the scenario has no {cam!r} camera; the episode format records both 'overhead' "
                             "and 'wrist' images")
    cam = scenario.cameras["overhead"]
    image_size = [int(cam.height), int(cam.width)]
    wrist = scenario.cameras["wrist"]
    if [int(wrist.height), int(wrist.width)] != image_size:
        raise ValueError(f"the overhead ({image_size}) and wrist ({[wrist.height, wrist.width]}) cameras must have "
                         "the same image size")
    header = {"task": task, "condition": condition, "seed": seed, "image_size": image_size}
    if action_noise > 0:  # only then: folders written before the option existed still resume
        header["action_noise"] = float(action_noise)
        header["action_noise_dims"] = "x y z yaw"
    policy = None
    if policy_checkpoint is not None:
        from rover_drake.policies.diffusion import DiffusionPolicy
        from rover_drake.checkpoints import weights_sha256

        policy = DiffusionPolicy.from_pretrained(policy_checkpoint)
        header["executor"] = "policy"
        header["policy_sha256"] = weights_sha256(policy_checkpoint)
        if direct_labels:  # only then: folders written before the option existed still resume
            header["labels"] = "direct"
        keep_failed = True
    prm = config = None
    if prm_checkpoint is not None:
        from rover_drake.checkpoints import weights_sha256
        from rover_drake.rollout.settings import LoopSettings, make_verifier, tts_config

        settings = LoopSettings(task=task, condition=condition, policy="dp", policy_checkpoint=str(policy_checkpoint),
                                verifier=str(prm_checkpoint))  # RoVer's defaults, loaded as `eval` loads them
        prm, _ = make_verifier(settings)
        config = tts_config(settings, prm)
        header["executor"] = "rover"
        header["prm_sha256"] = weights_sha256(prm_checkpoint)
    root = open_dataset(out, header)
    done = done_indices(root)
    summary = CollectSummary(out=root)
    todo = [i for i in range(episodes) if i not in done]
    summary.skipped = episodes - len(todo)
    bar = tqdm(todo, desc=f"collect {task}/{condition}", unit="ep", disable=not progress)
    for i in bar:
        if policy is None:
            result = run_expert_episode(t, condition, seed + i, scenario=scenario, render=True, record=True,
                                        action_noise=action_noise)
        else:
            result = run_policy_episode(t, policy, condition, seed + i, scenario=scenario,
                                        rise_first_labels=not direct_labels, prm=prm, config=config)
        meta = episode_meta(result, i, scenario.control_period)
        summary.attempted += 1
        summary.successes += int(result.success)
        if result.success or keep_failed:
            write_episode(root, i, meta, result.record)
            summary.kept += 1
            summary.kept_indices.append(i)
        else:
            write_rejected(root, i, meta)
        bar.set_postfix(success=f"{summary.successes}/{summary.attempted}")
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from rover_drake.tasks import TASK_NAMES
    from rover_drake.tasks.base import CONDITIONS

    parser.add_argument("--task", required=True, choices=TASK_NAMES)
    parser.add_argument("--condition", default="seen", choices=CONDITIONS)
    parser.add_argument("--episodes", type=int, required=True, help="episodes to run (seeds S .. S+E-1)")
    parser.add_argument("--out", required=True, help="output folder (created; a rerun resumes it)")
    parser.add_argument("--seed", type=int, default=0, help="base seed S: episode i uses seed S+i")
    parser.add_argument("--keep-failed", action="store_true", help="also keep episodes the expert failed")
    parser.add_argument("--scenario", default=None, help="station scenario YAML (default: the packaged one)")
    parser.add_argument("--action-noise", type=float, default=0.0,
                        help="DART: execute the expert + N(0, S^2) noise on x, y, z, yaw; record the clean expert action")
    parser.add_argument("--policy-checkpoint", default=None,
                        help="on-policy: execute this Diffusion Policy, record the expert's action at its states")
    parser.add_argument("--direct-labels", action="store_true",
                        help="with --policy-checkpoint: label with the expert moving across while it rises, not "
                             "its rise-in-place-first action")
    parser.add_argument("--verifier", "--prm-checkpoint", dest="prm_checkpoint", default=None,
                        help="with --policy-checkpoint: execute RoVer (that policy + this verifier checkpoint folder, "
                             "a PRM's or a locator's; direction-guided, K = 32) and record the expert's action at its "
                             "states")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    scenario = None
    if args.scenario:
        from rover_drake.station import load_scenario

        scenario = load_scenario(args.scenario)
    s = collect(args.task, args.condition, args.episodes, args.out, seed=args.seed, keep_failed=args.keep_failed,
                scenario=scenario, progress=not args.quiet, action_noise=args.action_noise,
                policy_checkpoint=args.policy_checkpoint, direct_labels=args.direct_labels,
                prm_checkpoint=args.prm_checkpoint)
    print(f"{s.out}: ran {s.attempted} episodes ({s.successes} successful), kept {s.kept}, "
          f"{s.skipped} already done")
    return 0
