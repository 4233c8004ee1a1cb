"""How a selector's rewards rank against the scripted expert, tick by tick: the loop hook (the rank statistics are
`rover_drake.stats`)."""

from __future__ import annotations

import numpy as np

from rover_drake.stats import spearman
from rover_drake.verifiers.reference import expert_action, pose_distance


class RankingRecorder:
    """An `on_tick` hook: at every fresh selection tick with finite rewards over >= 2 candidates, compares the
    selector's rewards with the scripted expert (from the loop's privileged observation).

    Per tick: `top1` (the chosen candidate is the one nearest to the expert, i.e. the oracle's choice among the
    same scored candidates), Spearman(reward, -distance to the expert), the chosen candidate's distance, the
    nearest one's (what the oracle would get) and the first proposal's (what the base policy would execute).
    `summary()` gives their means, JSON-ready.
    """

    def __init__(self, task) -> None:
        self.task = task
        self.top1: list[bool] = []
        self.rho: list[float] = []
        self.chosen_dist: list[float] = []
        self.oracle_dist: list[float] = []
        self.first_dist: list[float] = []

    def __call__(self, k, loop, context) -> None:
        diag = loop.diagram.GetOutputPort("diagnostics").Eval(context)  # cached: the tick's own selection
        if diag.source != "select" or diag.chosen < 0 or len(diag.rewards) < 2:
            return
        rewards = np.asarray(diag.rewards, dtype=np.float64)
        if not np.all(np.isfinite(rewards)):
            return
        obs = loop.diagram.GetOutputPort("observation").Eval(context)
        d = pose_distance(diag.candidates, expert_action(self.task, obs))
        best = int(np.argmin(d))
        self.top1.append(bool(d[diag.chosen] <= d[best] + 1e-12))
        self.rho.append(spearman(rewards, -d))
        self.chosen_dist.append(float(d[diag.chosen]))
        self.oracle_dist.append(float(d[best]))
        self.first_dist.append(float(d[0]))

    def summary(self) -> dict:
        def mean(v):
            v = [x for x in v if np.isfinite(x)]
            return round(float(np.mean(v)), 5) if v else None

        return {"ticks": len(self.top1), "top1_oracle": mean([float(t) for t in self.top1]),
                "spearman": mean(self.rho), "chosen_dist": mean(self.chosen_dist),
                "oracle_dist": mean(self.oracle_dist), "first_dist": mean(self.first_dist)}
