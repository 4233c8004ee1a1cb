"""A learned Diffusion Policy base (Chi et al., CNN variant), lerobot-style: configuration, modeling, policy, train.

    from rover_drake.policies.diffusion import DiffusionConfig, DiffusionPolicy
    policy = DiffusionPolicy.from_pretrained("runs/dp/final")
    policy.predict_action(obs, n=8, rng=np.random.default_rng(0))   # [8, n_action_steps, 7]

Training: `rover-drake train-policy --data DIR [DIR ...] --out RUN` (rover_drake/policies/diffusion/train.py).
"""

from .configuration_diffusion import DiffusionConfig
from .modeling_diffusion import DiffusionModel
from .policy_diffusion import DiffusionPolicy

__all__ = ["DiffusionConfig", "DiffusionModel", "DiffusionPolicy"]
