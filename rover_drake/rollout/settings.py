"""From flat settings to a built loop: the one recipe that the example, `rover-drake eval` and `bench loop` use.

    settings = LoopSettings(task="pick_place", N=8, M=24, mode="dg", alpha_deg=30)
    loop, notes = make_loop(settings, scene_seed=3)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

POLICIES = ("dp", "scripted")
DP_CHECKPOINT = "dp"  # models/checkpoints/dp: the shipped Diffusion Policy
MODES = ("dg", "random")


@dataclass(frozen=True)
class LoopSettings:
    """Everything that decides a loop, in plain values (JSON-ready, one dataclass for every entry point).

    Attributes:
        task, condition: which scenes (`rover_drake.tasks`).
        policy: the base policy: "dp" (the shipped Diffusion Policy, `policy_checkpoint` to use another) or
            "scripted" (the task's expert plus Gaussian pose noise); None: "dp" where its checkpoint exists.
        policy_checkpoint: a Diffusion Policy checkpoint folder (policy "dp"); None: models/checkpoints/dp.
        action_steps: the Diffusion Policy's executed chunk length Ta; None: its checkpoint's `n_action_steps`.
        dp_time_major: the Diffusion Policy's U-Net in its time-major form (True, the default) or PyTorch's own
            layers (False; the same function, a different summation order); `DiffusionPolicy(time_major=)`.
        pose_noise: the scripted policy's pose-noise std, normalized action units.
        rover: False runs the base policy alone (its first proposal, no PRM).
        N, M, mode, alpha_deg, refine_rounds: Algorithm 1's proposals, expansions, expansion mode, cone half-angle
            (degrees) and refinement rounds.
        expansion_sigma: the test-time expansion scale; None takes the verifier checkpoint's training `sigma_base`
            (the paper uses the same number for both).
        verifier: what ranks the candidates, a spec of `rover_drake.verifiers.factory.load_verifier`: a checkpoint
            folder (a PRM's, or a locator verifier's, bound to `task`), "consensus", "oracle", "prm" (the shipped
            PRM); None: the default verifier, the shipped locator verifier (else the shipped PRM, else an untrained
            one; the notes say which).
        reselect_every_step: re-select inside a chosen chunk at every tick.
        chunk_score_steps: judge a chunked proposal's candidates by the mean PRM reward over this many of its
            steps (`TtsConfig.chunk_score_steps`; 1 = first action only).
        cameras: False leaves the images out (scripted policies without RoVer only).
        privileged: carry the privileged observation (scene, object poses) in `obs["privileged"]` even for a
            learned policy, which ignores it; the evaluation's oracle and ranking statistics read the scripted
            expert's action from it.
        prm_score: what the PRM ranks by (`RoVerPrm.set_score_form`): None as trained, "head" the reward head
            alone (drops an "estimate" model's distance to its expert-pose regression).
        consensus_prior: rank by the PRM's reward under a consensus prior of this weight
            (`rover_drake.verifiers.consensus_prior.ConsensusPrior`: minus weight x |pose - mean of the proposals|^2 /
            (2 tau^2)); 0 ranks by the PRM alone; the path of a prior file (`rover-drake fit-consensus-prior`)
            gives this task's weight per pose dimension.
        prm_dtype: the PRM's scoring dtype: "auto" (bf16 only where native: AVX512-BF16/AMX CPUs or CUDA; fp32
            elsewhere; see rover_drake/precision.py), "fp32" (exact) or "bf16".
    """

    task: str = "pick_place"
    condition: str = "seen"
    policy: str | None = None
    policy_checkpoint: str | None = None
    action_steps: int | None = None
    dp_time_major: bool = True
    pose_noise: float = 0.3
    rover: bool = True
    N: int = 8
    M: int = 24
    mode: str = "dg"
    alpha_deg: float = 30.0
    expansion_sigma: float | None = None
    refine_rounds: int = 0
    verifier: str | None = None
    reselect_every_step: bool = False
    chunk_score_steps: int = 1
    cameras: bool = True
    privileged: bool = False
    prm_dtype: str = "auto"
    prm_score: str | None = None
    consensus_prior: float | str = 0.0

    def __post_init__(self) -> None:
        from rover_drake.fields import check_fields
        from rover_drake.precision import check_dtype_name
        from rover_drake.tasks import get_task

        check_fields(self)  # types first: "LoopSettings.alpha_deg must be a number, got 'wide'"
        check_dtype_name(self.prm_dtype)
        get_task(self.task).check_condition(self.condition)
        if self.policy is None:  # frozen dataclass: resolve the default once, so the settings say what ran
            object.__setattr__(self, "policy", default_policy_kind())
        if self.policy not in POLICIES:
            raise ValueError(f"unknown policy {self.policy!r}; expected one of {POLICIES}")
        if self.action_steps is not None:
            if self.policy != "dp":
                raise ValueError(f"action_steps applies to the Diffusion Policy (policy 'dp'), not {self.policy!r}")
            if isinstance(self.action_steps, bool) or int(self.action_steps) != self.action_steps \
                    or self.action_steps < 1:
                raise ValueError(f"action_steps must be an integer >= 1, got {self.action_steps!r}")
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}; expected one of {MODES}")
        if not (math.isfinite(self.alpha_deg) and 0.0 <= self.alpha_deg <= 180.0):
            raise ValueError(f"alpha_deg must be an angle in [0, 180] degrees, got {self.alpha_deg!r}")
        from rover_drake.fields import require

        label = "LoopSettings"
        require(self.N >= 1, label, "N", self.N, "an integer >= 1 (policy proposals per tick)")
        require(self.M >= 0, label, "M", self.M, "an integer >= 0 (expansions per tick)")
        require(math.isfinite(self.pose_noise) and self.pose_noise >= 0, label, "pose_noise", self.pose_noise,
                "a finite number >= 0 (normalized action units)")
        require(self.expansion_sigma is None or (math.isfinite(self.expansion_sigma) and self.expansion_sigma >= 0),
                label, "expansion_sigma", self.expansion_sigma, "null (the PRM's sigma_base) or a finite number >= 0")
        require(self.refine_rounds >= 0, label, "refine_rounds", self.refine_rounds, "an integer >= 0")
        require(self.chunk_score_steps >= 1, label, "chunk_score_steps", self.chunk_score_steps, "an integer >= 1")
        from rover_drake.verifiers.consensus_prior import check_prior_spec

        object.__setattr__(self, "consensus_prior", check_prior_spec(self.consensus_prior))


def dp_checkpoint(settings: "LoopSettings | None" = None):
    """The Diffusion Policy checkpoint folder the settings name (default: the shipped one), or None if absent."""
    from pathlib import Path

    from rover_drake.paths import checkpoints_dir

    if settings is not None and settings.policy_checkpoint:
        return Path(settings.policy_checkpoint)
    try:
        folder = checkpoints_dir() / DP_CHECKPOINT
    except FileNotFoundError:
        return None
    return folder if (folder / "model.safetensors").is_file() else None


@functools.lru_cache(maxsize=2)
def _load_dp(folder: str):
    """One loaded Diffusion Policy per folder and process: it keeps no episode state (the history is in the
    PolicySystem's Context), so every loop a worker builds can share it."""
    from rover_drake.policies.diffusion import DiffusionPolicy

    return DiffusionPolicy.from_pretrained(folder)


DEFAULT_POLICY_ENV = "ROVER_DRAKE_DEFAULT_POLICY"


def default_policy_kind() -> str:
    """"dp" where the shipped Diffusion Policy exists, else "scripted"; the environment variable
    ROVER_DRAKE_DEFAULT_POLICY (dp or scripted) overrides it, e.g. for a test suite about the scripted base."""
    import os

    forced = os.environ.get(DEFAULT_POLICY_ENV)
    if forced:
        if forced not in POLICIES:
            raise ValueError(f"{DEFAULT_POLICY_ENV}={forced!r}: expected one of {POLICIES}")
        return forced
    return "dp" if dp_checkpoint() is not None else "scripted"


def make_policy(settings: LoopSettings, task: Any) -> tuple[Any, str]:
    """The base policy the settings name, and a sentence saying what it is."""
    if settings.policy == "dp":
        folder = dp_checkpoint(settings)
        if folder is None:
            raise FileNotFoundError("policy 'dp' needs a Diffusion Policy checkpoint: none at models/checkpoints/dp; "
                                    "train one (rover-drake train-policy) and pass policy_checkpoint / --policy-checkpoint")
        policy = _load_dp(str(folder))
        if settings.action_steps is not None:
            policy = policy.with_action_steps(int(settings.action_steps))
        if policy.time_major != settings.dp_time_major:
            policy = policy.with_time_major(bool(settings.dp_time_major))
        form = ", time-major U-Net" if policy.time_major else ", PyTorch's conv layers"
        return policy, f"the Diffusion Policy {folder} (Ta = {policy.chunk_length}{form})"
    from rover_drake.policies import ScriptedNoisyPolicy

    return (ScriptedNoisyPolicy(task, pose_noise=settings.pose_noise),
            f"the scripted expert + N(0, {settings.pose_noise}^2) pose noise")


def make_verifier(settings: LoopSettings, device: str | None = None) -> tuple[Any, str]:
    """The verifier the settings name (`load_verifier`, bound to the settings' task), and a sentence saying which."""
    from rover_drake.verifiers.factory import load_verifier

    return load_verifier(settings.verifier, task=settings.task, dtype=settings.prm_dtype, device=device,
                         score_form=settings.prm_score, consensus_prior=settings.consensus_prior,
                         num_proposals=settings.N)


def tts_config(settings: LoopSettings, verifier: Any = None):
    """The TtsConfig of the settings; the expansion scale defaults to the verifier's training sigma_base."""
    from rover_drake.tts import TtsConfig

    sigma = settings.expansion_sigma
    if sigma is None:
        sigma = float(getattr(getattr(verifier, "config", None), "sigma_base", 0.1))
    return TtsConfig(num_proposals=settings.N, num_expansions=settings.M, mode=settings.mode,
                     alpha=math.radians(settings.alpha_deg), expansion_sigma=sigma,
                     refine_rounds=settings.refine_rounds, chunk_score_steps=settings.chunk_score_steps)


def make_loop(settings: LoopSettings, scene_seed: int, *, verifier: Any = None, policy: Any = None,
              meshcat: Any = None) -> tuple[Any, dict]:
    """Builds the loop of `settings` for the scene of `scene_seed`.

    `verifier` / `policy` reuse already-loaded objects (a worker running many episodes loads them once). Returns
    the RoVerLoop and notes {"policy": ..., "verifier": ...} saying what was used.
    """
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task

    task = get_task(settings.task)
    scene = task.sample_scene(scene_seed, settings.condition)
    notes = {"verifier": "none"}
    if policy is None:
        policy, notes["policy"] = make_policy(settings, task)
    else:
        notes["policy"] = type(policy).__name__
    config = None
    if settings.rover:
        if verifier is None:
            verifier, notes["verifier"] = make_verifier(settings)
        else:
            notes["verifier"] = settings.verifier or "given"
        config = tts_config(settings, verifier)
    loop = build_loop(task, scene, policy=policy, prm=verifier if settings.rover else None, config=config,
                      rover=settings.rover, meshcat=meshcat, reselect_every_step=settings.reselect_every_step,
                      cameras=settings.cameras, privileged=settings.privileged)
    return loop, notes
