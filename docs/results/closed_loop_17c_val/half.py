"""Screening scorers: the candidate nearest a point between the proposals' mean and the expert's action."""
import numpy as np
from rover_drake.eval.selectors import expert_action, pose_distance

class TowardExpert:
    """reward = -|pose - ((1 - f) m + f expert)|: f = 1 is the oracle, f = 0 consensus."""
    def __init__(self, task, f):
        from rover_drake.tasks import get_task
        self.task, self.f = get_task(task), float(f)
    def pre_encode(self, obs):
        return (expert_action(self.task, obs), None)
    def condition(self, cache, proposals):
        return (cache[0], np.asarray(proposals, dtype=np.float64)[:, :6].mean(0))
    def score(self, cache, actions):
        ex, m = cache
        t = np.clip(ex[:6], -1, 1)
        target = np.concatenate([(1 - self.f) * m + self.f * t, [0.0]])
        return -pose_distance(actions, target), np.zeros((len(actions), 6))
