"""`ScriptedNoisyPolicy`: the task's scripted expert plus pose noise, a stand-in base policy with errors to fix."""

from __future__ import annotations

from typing import Any

import numpy as np

from rover_drake.interfaces import ACTION_DIM, POSE_DIM
from rover_drake.policies.base import FRAMES
from rover_drake.tts.frames import state_rotation, world_to_local


class ScriptedNoisyPolicy:
    """Proposals = expert action + Gaussian noise (and an optional bias) on the 6-D pose.

    The expert is `rover_drake.tasks.get_task(task).expert_action(scene, obs)`, a function of the observation; the
    scene comes from `obs["privileged"]["scene"]` (PolicySystem puts it there), so the policy holds no per-episode
    state. The gripper is copied from the expert and flipped with probability `gripper_flip_prob` per proposal.

    Args:
        task: a task name or a Task object.
        pose_noise: std of the pose noise in normalized action units (0.3: well above sigma_base = 0.1, so that RoVer has
            something to fix); one number for all six pose dimensions, or six (x, y, z, roll, pitch, yaw).
        bias: a fixed 6-D pose offset added to every proposal (a systematically wrong policy).
        frame: "world", or "local" to emit end-effector-frame deltas (Dita-style), for the frame handling.
        chunk_length: T > 1 emits [n, T, 7] chunks (MoDE-style): the expert action repeated with fresh noise per
            step, for the chunk handling.
        clip: clip the pose to [-1, 1] like a policy trained on normalized actions would.
    """

    def __init__(
        self,
        task: Any,
        pose_noise: float = 0.3,
        bias=None,
        frame: str = "world",
        chunk_length: int = 1,
        gripper_flip_prob: float = 0.0,
        clip: bool = True,
    ) -> None:
        if isinstance(task, str):
            from rover_drake.tasks import get_task

            task = get_task(task)
        if not callable(getattr(task, "expert_action", None)):
            raise ValueError(f"task must be a task name or a Task with expert_action(scene, obs), got {task!r}")
        noise = np.asarray(pose_noise, dtype=np.float64)
        if noise.shape not in ((), (POSE_DIM,)) or not (np.all(np.isfinite(noise)) and np.all(noise >= 0)):
            raise ValueError(f"pose_noise must be a finite number >= 0 or {POSE_DIM} of them, got {pose_noise!r}")
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        if int(chunk_length) != chunk_length or chunk_length < 1:
            raise ValueError(f"chunk_length must be an integer >= 1, got {chunk_length!r}")
        if not 0.0 <= gripper_flip_prob <= 1.0:
            raise ValueError(f"gripper_flip_prob must be in [0, 1], got {gripper_flip_prob!r}")
        b = np.zeros(POSE_DIM) if bias is None else np.asarray(bias, dtype=np.float64)
        if b.shape != (POSE_DIM,) or not np.all(np.isfinite(b)):
            raise ValueError(f"bias must be {POSE_DIM} finite numbers, got {bias!r}")
        self.task = task
        self.pose_noise = float(noise) if noise.ndim == 0 else noise
        self.bias = b
        self.frame = frame
        self.chunk_length = int(chunk_length)
        self.gripper_flip_prob = float(gripper_flip_prob)
        self.clip = clip

    def expert(self, obs: dict) -> np.ndarray:
        """The noise-free expert action (world frame) for this observation."""
        priv = obs.get("privileged") or {}
        if "scene" not in priv:
            raise ValueError('ScriptedNoisyPolicy needs obs["privileged"]["scene"] (the task scene)')
        a = np.asarray(self.task.expert_action(priv["scene"], obs), dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"expert_action returned shape {a.shape}, expected ({ACTION_DIM},)")
        return a

    def predict_action(self, obs: dict, n: int, rng: np.random.Generator) -> np.ndarray:
        """n noisy expert proposals: [n, 7], or [n, T, 7] when chunk_length > 1."""
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        T = self.chunk_length
        a = np.repeat(self.expert(obs)[None, None], n, axis=0).repeat(T, axis=1)  # [n, T, 7]
        a[..., :POSE_DIM] += self.bias + rng.normal(0.0, self.pose_noise, size=(n, T, POSE_DIM))
        if self.gripper_flip_prob > 0:
            flip = rng.random((n, T)) < self.gripper_flip_prob
            a[..., -1] = np.where(flip, -np.sign(a[..., -1] + 1e-12), a[..., -1])
        if self.clip:
            a[..., :POSE_DIM] = np.clip(a[..., :POSE_DIM], -1.0, 1.0)
        if self.frame == "local":
            # The policy "sees" its own end-effector frame: world deltas rotated by R_WE^T.
            a = world_to_local(a, state_rotation(obs["state"]))
        return a[:, 0] if T == 1 else a
