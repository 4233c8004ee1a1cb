"""Policy-proposal tuples: what they are made of, how they mix with anchors, how recorded proposals reach training
(`rover-drake prm-proposals` -> `load_demonstrations(proposals=...)` -> `train-prm --proposals`)."""

import json

import numpy as np
import pytest
import torch
from prm_helpers import train_on_biased_proposals

from rover_drake.eval.policy_proposals import record
from rover_drake.verifiers.prm.dataset import load_demonstrations, proposals_file, synthetic_expert, synthetic_steps
from rover_drake.verifiers.prm.policy_tuples import mix_policy_tuples, sample_policy_tuples
from rover_drake.verifiers.prm.sampling import sample_anchor_tuples


def _proposals(b=64, p=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    props = torch.rand(b, p, 7, generator=g) * 1.6 - 0.8
    props[..., 6] = torch.where(torch.rand(b, 1, generator=g) < 0.5, -0.7, 0.9)  # one voted gripper per tick
    return props


def test_candidates_are_distinct_proposals_half_of_them_moved_by_the_expansion():
    props = _proposals()
    cands = sample_policy_tuples(props, 5, 0.1, torch.Generator().manual_seed(1))
    assert cands.shape == (64, 5, 7)
    # each candidate's nearest proposal, and how far it was moved from it
    gap = (cands[:, :, None, :6] - props[:, None, :, :6]).norm(dim=-1)  # [B, 5, P]
    moved_by, source = gap.min(dim=-1)
    unmoved = moved_by < 1e-6
    assert 0.35 < float(unmoved.float().mean()) < 0.65  # half stay exactly a proposal
    assert float(moved_by[~unmoved].mean()) == pytest.approx(0.1 * 6 ** 0.5, rel=0.15)  # E|N(0, 0.1^2 I6)|
    for row in range(64):
        kept = source[row][unmoved[row]].tolist()
        assert len(kept) == len(set(kept))  # drawn without replacement
    assert torch.equal(cands[..., 6], props[:, :5, 6])  # the tick's voted gripper
    again = sample_policy_tuples(props, 5, 0.1, torch.Generator().manual_seed(1))
    assert torch.equal(cands, again)
    # clipped as the loop clips; more candidates than proposals repeats proposals
    edge = torch.full((4, 2, 7), 0.99)
    wide = sample_policy_tuples(edge, 6, 5.0, torch.Generator().manual_seed(2))
    assert wide.shape == (4, 6, 7) and wide[..., :6].abs().max() <= 1.0 and (wide[..., :6].abs() == 1.0).any()
    with pytest.raises(ValueError, match="NaN or inf"):
        sample_policy_tuples(torch.full((1, 2, 7), float("nan")), 2, 0.1)
    with pytest.raises(ValueError, match=r"\[B, P >= 1, 7\]"):
        sample_policy_tuples(torch.zeros(3, 7), 2, 0.1)


def test_mixing_replaces_only_rows_that_have_proposals():
    expert = torch.zeros(64, 7)
    anchors = sample_anchor_tuples(expert, generator=torch.Generator().manual_seed(0)).actions
    props = _proposals()
    props[::2] = float("nan")  # even ticks have no recorded proposals
    gen = torch.Generator().manual_seed(3)
    state = gen.get_state()
    assert mix_policy_tuples(anchors, props, 0.0, 0.1, gen) is anchors
    assert mix_policy_tuples(anchors, None, 1.0, 0.1, gen) is anchors
    assert torch.equal(gen.get_state(), state)  # nothing drawn: anchor-only runs draw what they always drew
    mixed = mix_policy_tuples(anchors, props, 1.0, 0.1, gen)
    assert torch.equal(mixed[::2], anchors[::2])
    gap = (mixed[1::2, :, None, :6] - props[1::2, None, :, :6]).norm(dim=-1).min(dim=-1).values
    assert float(gap.max()) < 1.0 and not torch.equal(mixed[1::2], anchors[1::2])
    half = mix_policy_tuples(anchors, props, 0.5, 0.1, torch.Generator().manual_seed(4))
    changed = (half != anchors).flatten(1).any(dim=1)
    assert not changed[::2].any() and 0.2 < float(changed[1::2].float().mean()) < 0.8


class HistoryPolicy:
    """A stand-in base policy with a two-step history: the synthetic expert plus a shared bias and noise."""

    n_obs_steps = 2

    def predict_action(self, obs, n, rng):
        state = np.asarray(obs["state"], dtype=np.float32)
        assert state.shape == (2, 8)  # the history reaches the policy
        a = np.repeat(synthetic_expert(state[-1:]).astype(np.float64), n, axis=0)
        a[:, :6] = np.clip(a[:, :6] + 0.2 + rng.normal(0, 0.05, (n, 6)), -1, 1)
        a[:, 6] = rng.choice([-0.5, 0.8], size=n)
        return a[:, None, :]


def _demos(tmp_path):
    from rover_drake.data.writer import open_dataset, write_episode

    steps = synthetic_steps(120, image_size=32, seed=2, episode_length=20)
    roots = []
    for k, task in enumerate(("pick_place", "push_button")):
        root = open_dataset(tmp_path / f"demos_{task}", {"task": task, "condition": "seen", "seed": 0,
                                                        "image_size": [32, 32]})
        for ep in range(3):
            sl = slice(60 * k + 20 * ep, 60 * k + 20 * ep + 20)
            meta = {"task": task, "condition": "seen", "seed": 400 + ep, "instruction": f"do {task}",
                    "steps": 20, "success": True, "image_size": [32, 32]}
            arrays = {"overhead": steps.overhead[sl], "wrist": steps.wrist[sl], "state": steps.state[sl],
                      "action": steps.action[sl], "time": np.arange(20) * 0.1}
            write_episode(root, ep, meta, arrays)
        roots.append(root)
    return roots


def test_recorded_proposals_reach_the_training_ticks_and_the_run(tmp_path):
    from rover_drake.cli import main

    roots = _demos(tmp_path)
    props_dir = record(HistoryPolicy(), roots[0], tmp_path / "props", n=4, seed=0, progress=False)
    files = sorted(props_dir.glob("*.npz"))
    assert len(files) == 3
    first = np.load(files[0])["proposals"]
    assert first.shape == (20, 4, 7) and np.all(first[..., 6] == first[:, :1, 6])  # voted gripper per tick
    # resumable: finished episodes are kept as they are; other settings are refused
    stamp = files[0].stat().st_mtime_ns
    files[1].unlink()
    record(HistoryPolicy(), roots[0], props_dir, n=4, seed=0, progress=False)
    assert files[0].stat().st_mtime_ns == stamp and files[1].is_file()
    with pytest.raises(ValueError, match="other settings"):
        record(HistoryPolicy(), roots[0], props_dir, n=8, seed=0, progress=False)

    demos = load_demonstrations(roots, subsample=1.0, seed=0, image_size=32, proposals=[props_dir])
    assert demos.proposals.shape == (120, 4, 7)
    assert np.array_equal(demos.has_proposals, demos.task == "pick_place")
    ep0 = np.load(proposals_file(props_dir, roots[0] / "episode_000000"))["proposals"]
    assert np.array_equal(demos.proposals[:20], ep0)
    train, val = demos.split_by_episode(0.34, seed=0)
    assert train.proposals.shape[1:] == (4, 7) and np.isnan(val.proposals[~val.has_proposals]).all()
    with pytest.raises(ValueError, match="not among the demonstration folders"):
        load_demonstrations(roots[1], image_size=32, proposals=[props_dir])
    (props_dir / "episode_000002.npz").unlink()
    with pytest.raises(ValueError, match="rerun `rover-drake prm-proposals`"):
        load_demonstrations(roots, image_size=32, proposals=[props_dir])
    with pytest.raises(ValueError, match="not a proposals folder"):
        load_demonstrations(roots, image_size=32, proposals=[tmp_path])
    record(HistoryPolicy(), roots[0], props_dir, n=4, seed=0, progress=False)

    # train-prm holds out episodes with its seed: take the first seed whose split holds out one episode of each
    # task, so that the pick_place proposals are validated and the push_button episode (none) is not
    seed = next(s for s in range(50)
                if set(demos.split_by_episode(0.34, seed=s)[1].task.tolist()) == {"pick_place", "push_button"})
    held = demos.split_by_episode(0.34, seed=seed)[1]
    out = tmp_path / "run"
    rc = main(["train-prm", "--data", *map(str, roots), "--proposals", str(props_dir), "--subsample", "1.0",
               "--preset", "tiny", "--epochs", "1", "--val-fraction", "0.34", "--out", str(out), "--seed", str(seed),
               "--set", "batch_size=8", "--set", "policy_tuple_fraction=0.5"])
    assert rc == 0
    per_task = json.loads((out / "val_by_task.json").read_text())
    assert set(per_task) == {"all", "pick_place", "push_button"}
    with_props = [t for t in per_task if t != "all" and "val_policy_pairwise_acc" in per_task[t]]
    assert with_props == ["pick_place"]  # the held-out pick_place episode's proposals were ranked, only they
    n_pp = int((held.task == "pick_place").sum())
    assert per_task["all"]["val_policy_ticks"] == per_task["pick_place"]["val_policy_ticks"] == n_pp == 20
    assert 0.0 <= per_task["all"]["val_policy_top1"] <= 1.0


def test_training_on_policy_tuples_learns_to_rank_the_policys_proposals():
    """Proposals share a bias of 0.3 per pose axis, so their mean is far from the expert. On held-out ticks the PRM
    trained on their tuples ranks them by closeness to the expert: measured 0.91 pairwise and 0.79 top-1 after 3
    epochs, where the same run on anchors only (policy_tuple_fraction=0) reaches 0.73 and 0.43."""
    last = train_on_biased_proposals(policy_tuple_fraction=1.0)
    assert last["val_policy_pairwise_acc"] >= 0.85, last
    assert last["val_policy_top1"] >= 0.6, last  # chance is 1 in 5
