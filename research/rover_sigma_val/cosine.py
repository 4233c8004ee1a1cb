"""Exploratory, not a shipped option: RoVer-DG with the shipped PRM's estimate term -|a - e|^2 / (2 tau^2) replaced
by cos(a, e) / (2 tau^2), direction agreement with the PRM's expert-pose estimate e regardless of the candidate's
magnitude (the estimate term favours candidates that move less). Runs in this process (one worker) so that the
patch applies. usage: python cosine.py OUT CELL [CELL ...]"""
import sys

import torch

from rover_drake.eval.runner import EvalConfig, evaluate
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm


def cosine_reward(self, pose, expert):
    tau2 = (2.0 * self.estimate_log_tau).exp()
    return torch.nn.functional.cosine_similarity(pose.float(), expert.float().expand_as(pose), dim=-1, eps=1e-6) \
        / (2.0 * tau2)


RoVerPrm._estimate_reward = cosine_reward
torch.set_num_threads(1)
cfg = EvalConfig(tasks=tuple(sys.argv[2:]), methods=("rover_dg",), seeds="val", seed_offset=600, episodes=10,
                 policy="dp", expansion_sigma=0.1)
evaluate(cfg, sys.argv[1], workers=1)
