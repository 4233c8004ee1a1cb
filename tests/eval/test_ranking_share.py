"""The share of the oracle's gain (`rover-drake prm-ranking`): exact on hand-made ticks, 1 for a perfect verifier,
and the CLI's source parsing."""

import numpy as np
import pytest

from rover_drake.eval.action_analysis import RecordedExpertNoise
from rover_drake.eval.ranking_share import ShareTally, measure, parse_source, pick_consensus
from rover_drake.verifiers.reference import pose_distance
from rover_drake.verifiers.prm.dataset import synthetic_expert, synthetic_steps


def _pose(*xyz):
    a = np.zeros(7)
    a[: len(xyz)] = xyz
    return a


def test_shares_on_a_hand_made_tick():
    expert = _pose(0.0)
    # proposals at x = 0.4 and 0.2 (mean 0.3), expansions at 0.05 and 0.31: d = 0.4, 0.2, 0.05, 0.31
    cands = np.stack([_pose(0.4), _pose(0.2), _pose(0.05), _pose(0.31)])
    assert pick_consensus(cands, 2) == 3  # nearest to the proposals' mean 0.3
    tally = ShareTally()
    tally.add(cands, rewards=np.array([0.0, 1.0, 0.5, 0.2]), expert=expert, num_proposals=2)
    s = tally.summary()
    # oracle gain 0.4 - 0.05 = 0.35; the PRM picks d = 0.2 (gain 0.2), consensus d = 0.31 (gain 0.09)
    assert s["prm_share"] == pytest.approx(0.2 / 0.35) and s["consensus_share"] == pytest.approx(0.09 / 0.35)
    assert s["prm_top1"] == 0 and s["consensus_top1"] == 0 and s["ticks"] == 1
    # a tick whose first proposal is already the nearest adds no oracle gain; a worse pick then counts negative
    tally.add(np.stack([_pose(0.0), _pose(0.3)]), rewards=np.array([0.0, 1.0]), expert=expert, num_proposals=2)
    assert tally.summary()["prm_share"] == pytest.approx((0.2 - 0.3) / 0.35)


def test_follow_is_the_slope_of_each_pick_on_the_expert():
    """The PRM picks half the expert's translation, consensus a fixed point, the first proposal the expert itself
    (in y: minus it); their slopes are 0.5, 0 and 1 (-1), per dim."""
    rng = np.random.default_rng(0)
    tally = ShareTally()
    for _ in range(20):
        x = rng.uniform(-0.8, 0.8, 3)
        first = _pose(x[0], -x[1], x[2])
        # candidates: the first proposal, a second one, then the PRM's pick and consensus's (the two proposals'
        # mean is 0.5 (first + second), so consensus picks row 3 when it is that point)
        second = _pose(0.2, 0.2, 0.2) * 2 - first
        cands = np.stack([first, second, _pose(*(0.5 * x)), _pose(0.2, 0.2, 0.2)])
        tally.add(cands, rewards=np.array([0.0, 0.0, 1.0, 0.0]), expert=_pose(*x), num_proposals=2)
    s = tally.summary()
    assert s["prm_follow"] == pytest.approx([0.5] * 3)
    assert s["consensus_follow"] == pytest.approx([0.0] * 3, abs=1e-9)
    assert s["first_follow"] == pytest.approx([1.0, -1.0, 1.0])


class PerfectVerifier:
    """Knows the synthetic problem's expert from the state: rewards are minus the distance to it."""

    def pre_encode(self, obs):
        return synthetic_expert(np.asarray(obs["state"], dtype=np.float32)[None])[0]

    def score(self, cache, actions):
        return -pose_distance(actions, cache), np.zeros((len(actions), 6))


class AntiVerifier(PerfectVerifier):
    def score(self, cache, actions):
        return pose_distance(actions, cache), np.zeros((len(actions), 6))


def _episodes(tmp_path):
    from rover_drake.data import EpisodeDataset
    from rover_drake.data.writer import open_dataset, write_episode

    steps = synthetic_steps(40, image_size=16, seed=3, episode_length=20)
    root = open_dataset(tmp_path / "demos", {"task": "pick_place", "condition": "seen", "seed": 0,
                                             "image_size": [16, 16]})
    for ep in range(2):
        sl = slice(20 * ep, 20 * ep + 20)
        write_episode(root, ep, {"task": "pick_place", "condition": "seen", "seed": 50000 + ep,
                                 "instruction": "pick", "steps": 20, "success": True, "image_size": [16, 16]},
                      {"overhead": steps.overhead[sl], "wrist": steps.wrist[sl], "state": steps.state[sl],
                       "action": steps.action[sl], "time": np.arange(20) * 0.1})
    return list(EpisodeDataset(root))


def test_a_perfect_verifier_captures_the_whole_gain_and_an_inverted_one_loses(tmp_path):
    episodes = _episodes(tmp_path)
    noisy = RecordedExpertNoise(0.3)
    good = measure(PerfectVerifier(), noisy, episodes, stride=3, seed=0)
    bad = measure(AntiVerifier(), noisy, episodes, stride=3, seed=0)
    assert set(good) == {"pick_place", "all"} and good["all"]["ticks"] == 2 * 7
    assert good["all"]["prm_share"] == pytest.approx(1.0) and good["all"]["prm_top1"] == 1.0
    assert good["all"]["prm_spearman"] == pytest.approx(1.0)
    assert bad["all"]["prm_share"] < 0 and bad["all"]["prm_spearman"] == pytest.approx(-1.0)
    # the same seed draws the same candidates, so consensus does not depend on the verifier
    assert 0 < good["all"]["consensus_share"] == bad["all"]["consensus_share"] < 1


def test_a_verifier_per_task_scores_each_task_with_its_own(tmp_path):
    """A locator verifier is bound to a task: `measure` takes a mapping from the episodes' task to a scorer."""
    episodes = _episodes(tmp_path)
    noisy = RecordedExpertNoise(0.3)
    routed = measure({"pick_place": PerfectVerifier(), "stack_bowls": AntiVerifier()}, noisy, episodes, stride=3)
    assert routed == measure(PerfectVerifier(), noisy, episodes, stride=3)
    with pytest.raises(ValueError, match="no verifier for task 'pick_place'"):
        measure({"stack_bowls": PerfectVerifier()}, noisy, episodes, stride=3)


def test_the_estimate_yardstick_is_exact_without_noise_and_leaves_the_other_rules_alone(tmp_path):
    """estimate@0 is the oracle; a coarse estimate captures less; adding yardsticks changes no other rule."""
    episodes = _episodes(tmp_path)
    noisy = RecordedExpertNoise(0.3)
    plain = measure(PerfectVerifier(), noisy, episodes, stride=3, seed=0)
    refs = measure(AntiVerifier(), noisy, episodes, stride=3, seed=0, reference_noise=[0.0, 1.0])["all"]
    assert refs["estimate@0_share"] == pytest.approx(1.0) and refs["estimate@0_top1"] == 1.0
    assert refs["estimate@1_share"] < 0.9
    assert refs["consensus_share"] == plain["all"]["consensus_share"]
    with pytest.raises(ValueError, match="reference noise"):
        measure(PerfectVerifier(), noisy, episodes, reference_noise=[-0.1])


def test_proposal_sources_parse_or_say_what_is_expected():
    assert parse_source("dp") == ("dp", None) and parse_source("scripted:0.45") == ("scripted", 0.45)
    for bad in ("scripted", "scripted:-1", "scripted:x", "noisy:0.1"):
        with pytest.raises(ValueError, match="scripted:S"):
            parse_source(bad)
