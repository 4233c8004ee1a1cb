import os
if os.environ.get("PERTURB"):
    import numpy as np
    eps = float(os.environ["PERTURB"]); salt = int(os.environ.get("PERTURB_SEED", "0"))
    import rover_drake.policies.diffusion.policy_diffusion as pd
    _orig = pd.DiffusionPolicy.predict_action
    def _pa(self, obs, n, rng):
        a = _orig(self, obs, n, rng)
        g = np.random.default_rng([int(float(np.abs(np.asarray(obs["state"])).sum()) * 1e6) % 2**32, salt])
        return np.clip(a + eps * g.standard_normal(a.shape), -1.0, 1.0)
    pd.DiffusionPolicy.predict_action = _pa
if os.environ.get("FORCE_TM"):
    import dataclasses
    import rover_drake.rollout.settings as rs
    _mp = rs.make_policy
    def _make_policy(settings, *a, **k):
        return _mp(dataclasses.replace(settings, dp_time_major=True), *a, **k)
    rs.make_policy = _make_policy
