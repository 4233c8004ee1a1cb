"""PRM training on a problem with a known answer, checkpoints, resume, and the train-prm CLI."""

import json

import numpy as np
import pytest
import torch

from prm_helpers import make_obs
from rover_drake.checkpoints import CheckpointError
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.dataset import load_demonstrations, synthetic_steps
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.verifiers.prm.train import train_prm
from rover_drake.threads import default_threads


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A short run on the synthetic problem (expert action = a fixed function of the state)."""
    # the cores actually free: 2 threads beside a busy core ran this module 10x slower
    torch.set_num_threads(default_threads())
    # k_adapt=1 spreads better/worse samples at the anchor-expert distance (still clipped to sigma_base);
    # one resampler latent per camera keeps the sequence short, so ~700 steps fit in ~40 s on 2 cores.
    cfg = PrmConfig.preset("tiny", epochs=5, k_adapt=1.0, batch_size=64, lr=4e-3, resampler_latents=1,
                           lambda_rew=2.0)
    data = synthetic_steps(10000, image_size=cfg.image_size, seed=0)
    train, val = data.split_by_episode(0.1, seed=0)
    val = val.subset(np.arange(200))
    out = tmp_path_factory.mktemp("prm_run")
    return train_prm(cfg, train, val, out_dir=out, progress=False), val


def test_training_learns_the_known_answer(trained):
    result, _ = trained
    first, last = result.history[0], result.history[-1]
    # untrained ~0.5 and epoch 1 ~0.78; the last epoch lands 0.88-0.92 across CPUs (kernels round differently)
    assert last["val_pairwise_acc"] >= 0.85, result.history
    assert last["val_cosine"] >= 0.8, result.history
    assert last["val_spearman"] > first["val_spearman"]
    assert last["val_angle_deg"] < first["val_angle_deg"]
    assert last["train_loss"] < first["train_loss"]


def test_run_folder_and_checkpoint_round_trip(trained):
    result, val = trained
    out = result.out_dir
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == list(range(1, 6))
    assert (out / "curves.png").stat().st_size > 1000
    for name in ("config.json", "model.safetensors", "optimizer.safetensors", "optimizer.json",
                 "trainer_state.json"):
        assert (out / "last" / name).is_file()
    loaded = RoVerPrm.from_pretrained(out / "final", device="cpu").eval()
    obs, expert = val.batch(np.arange(1))
    obs1 = {k: v[0] for k, v in obs.items()}
    acts = np.random.default_rng(0).uniform(-0.5, 0.5, (16, 7)).astype(np.float32)
    r0, d0 = result.model.score(result.model.pre_encode(obs1), acts)
    r1, d1 = loaded.score(loaded.pre_encode(obs1), acts)
    assert torch.equal(r0, r1) and torch.equal(d0, d1)
    # the trained model prefers the expert over perturbed copies of it, and points toward it
    probe = np.repeat(expert, 9, axis=0)
    probe[1:, :6] += np.random.default_rng(1).normal(0, 0.15, (8, 6))
    r, d = loaded.score(loaded.pre_encode(obs1), probe)
    assert int(r.argmax()) == 0
    # directions at the perturbed copies point back toward the expert, on average well within 90 degrees
    toward = torch.as_tensor(expert[0, :6] - probe[1:, :6], dtype=torch.float32)
    cos = torch.nn.functional.cosine_similarity(d[1:], toward, dim=-1)
    assert float(cos.mean()) > 0.5, cos


def test_bad_checkpoints_give_clear_errors(trained, tmp_path):
    result, _ = trained
    src = result.out_dir / "final"
    with pytest.raises(FileNotFoundError, match="checkpoint folder not found"):
        RoVerPrm.from_pretrained(tmp_path / "nope")
    # weights for another architecture
    bad_cfg = tmp_path / "mismatch"
    bad_cfg.mkdir()
    (bad_cfg / "model.safetensors").write_bytes((src / "model.safetensors").read_bytes())
    PrmConfig.preset("tiny", hidden_size=96).save(bad_cfg / "config.json")
    with pytest.raises(CheckpointError, match="do not match config.json"):
        RoVerPrm.from_pretrained(bad_cfg)
    # a truncated weights file
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "config.json").write_text((src / "config.json").read_text())
    (corrupt / "model.safetensors").write_bytes((src / "model.safetensors").read_bytes()[:5000])
    with pytest.raises(CheckpointError, match="corrupt"):
        RoVerPrm.from_pretrained(corrupt)
    # a garbled config
    (corrupt / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        RoVerPrm.from_pretrained(corrupt)
    # weights that read but hold a NaN
    nan = tmp_path / "nan"
    nan.mkdir()
    (nan / "config.json").write_text((src / "config.json").read_text())
    _write_with_a_nan(src / "model.safetensors", nan / "model.safetensors")
    with pytest.raises(CheckpointError, match=r"weights in .*nan contain NaN/inf"):
        RoVerPrm.from_pretrained(nan)


def _write_with_a_nan(src, dst):
    """A copy of a safetensors file with one entry of its first floating-point tensor set to NaN."""
    from safetensors.torch import load_file, save_file

    state = load_file(str(src))
    name = next(k for k, v in state.items() if v.is_floating_point())
    state[name] = state[name].clone()
    state[name].view(-1)[0] = float("nan")
    save_file(state, str(dst))


def _plotted(fig, key):
    """(epochs, values) of the curve labelled `key` in a saved training-curves figure."""
    line = next(ln for ax in fig.axes for ln in ax.lines if ln.get_label() == key)
    return list(line.get_xdata()), list(line.get_ydata())


def test_resume_continues_exactly(tmp_path, saved_figures):
    cfg = PrmConfig.preset("tiny", epochs=2, batch_size=16)
    data = synthetic_steps(160, image_size=cfg.image_size, seed=1, episode_length=16)
    train, val = data.split_by_episode(0.2, seed=0)
    full = train_prm(cfg, train, val, out_dir=tmp_path / "full", progress=False, max_steps_per_epoch=3)
    # an "interrupted" run: stopped after epoch 1, then resumed to 2 epochs
    train_prm(PrmConfig.preset("tiny", epochs=1, batch_size=16), train, val, out_dir=tmp_path / "cut",
              progress=False, max_steps_per_epoch=3)
    resumed = train_prm(cfg, train, val, out_dir=tmp_path / "cut", resume=True, progress=False,
                        max_steps_per_epoch=3)
    assert [r["epoch"] for r in resumed.history] == [1, 2]
    a, b = full.model.state_dict(), resumed.model.state_dict()
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)
    # the resumed run's curves plot metrics.jsonl, the epoch before the interruption included
    rows = [json.loads(line) for line in (tmp_path / "cut" / "metrics.jsonl").read_text().splitlines()]
    assert (tmp_path / "cut" / "curves.png").stat().st_size > 1000
    for key in ("train_loss", "val_pairwise_acc", "val_spearman", "val_angle_deg"):
        assert _plotted(saved_figures["curves.tmp.png"], key) == ([1, 2], [r[key] for r in rows]), key
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train_prm(cfg, train, val, out_dir=tmp_path / "empty", resume=True, progress=False)
    # a damaged last checkpoint is refused, naming what is wrong, before any training step
    import shutil

    def damaged(name, damage):
        run = tmp_path / name
        shutil.copytree(tmp_path / "cut", run)
        damage(run / "last")
        return run

    def truncate(last):
        data = (last / "optimizer.safetensors").read_bytes()
        (last / "optimizer.safetensors").write_bytes(data[: len(data) // 2])

    def fewer_params(last):
        meta = json.loads((last / "optimizer.json").read_text())
        meta["param_groups"][0]["params"] = meta["param_groups"][0]["params"][:-1]
        (last / "optimizer.json").write_text(json.dumps(meta))

    cases = [(truncate, r"optimizer\.safetensors is corrupt"),
             (lambda last: (last / "optimizer.json").write_text("{cut"), r"optimizer state .* is not valid JSON"),
             (fewer_params, r"optimizer state in .* does not match the model"),
             (lambda last: _write_with_a_nan(last / "model.safetensors", last / "model.safetensors"),
              r"weights in .* contain NaN/inf")]
    for k, (damage, message) in enumerate(cases):
        run = damaged(f"damaged_{k}", damage)
        with pytest.raises(CheckpointError, match=message):
            train_prm(cfg, train, val, out_dir=run, resume=True, progress=False, max_steps_per_epoch=3)
        assert [json.loads(r)["epoch"] for r in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2]


def test_demonstrations_and_cli(tmp_path):
    from rover_drake.cli import main
    from rover_drake.data.writer import open_dataset, write_episode

    steps = synthetic_steps(120, image_size=32, seed=2, episode_length=20)
    roots = []
    for k, (task, instruction) in enumerate((("pick_place", "pick up the block"), ("push_button", "press it"))):
        root = open_dataset(tmp_path / f"demos_{task}", {"task": task, "condition": "seen", "seed": 0,
                                                        "image_size": [32, 32]})
        for ep in range(3):
            sl = slice(60 * k + 20 * ep, 60 * k + 20 * ep + 20)
            meta = {"task": task, "condition": "seen", "seed": ep, "instruction": instruction,
                    "steps": 20, "success": True, "image_size": [32, 32]}
            arrays = {"overhead": steps.overhead[sl], "wrist": steps.wrist[sl], "state": steps.state[sl],
                      "action": steps.action[sl], "time": np.arange(20) * 0.1}
            write_episode(root, ep, meta, arrays)
        roots.append(root)
    demos = load_demonstrations(roots[0], subsample=0.5, seed=0, image_size=32)
    assert 10 < len(demos) < 50 and set(demos.episode) == {0, 1, 2}
    assert demos.instructions == ["pick up the block"] and set(demos.task) == {"pick_place"}
    both = load_demonstrations(roots, subsample=1.0, seed=0, image_size=32)
    # episodes are numbered across folders (each folder restarts at 0), and every tick keeps its task
    assert set(both.episode) == set(range(6)) and len(both) == 120
    assert [int((both.task == t).sum()) for t in ("pick_place", "push_button")] == [60, 60]
    assert set(both.task[both.episode >= 3]) == {"push_button"}
    assert sorted(both.by_task()) == ["pick_place", "push_button"]
    with pytest.raises(ValueError, match="image_size=64"):
        load_demonstrations(roots[0], image_size=64)
    out = tmp_path / "run"
    rc = main(["train-prm", "--data", *map(str, roots), "--subsample", "1.0", "--preset", "tiny", "--epochs", "1",
               "--val-fraction", "0.34", "--out", str(out), "--set", "batch_size=8"])
    assert rc == 0 and (out / "final" / "model.safetensors").is_file()
    per_task = json.loads((out / "val_by_task.json").read_text())
    # the final model is the trained one, and its per-task validation is what val_by_task.json says: recomputed
    # here from the model file on the same held-out episodes
    from rover_drake.verifiers.prm.train import evaluate_by_task

    final = RoVerPrm.from_pretrained(out / "final", device="cpu").eval()
    torch.manual_seed(final.config.seed)
    untrained = RoVerPrm(final.config, device="cpu").state_dict()
    assert any(not torch.equal(v, untrained[k]) for k, v in final.state_dict().items())
    _, held = both.split_by_episode(0.34, seed=final.config.seed)
    again = evaluate_by_task(final, held, final.config)
    assert set(again) == set(per_task)
    for name, m in per_task.items():
        assert again[name] == pytest.approx(m, rel=1e-5, abs=1e-6), name
    assert "all" in per_task and set(per_task) - {"all"} <= {"pick_place", "push_button"}
    assert sum(v["ticks"] for k, v in per_task.items() if k != "all") == per_task["all"]["ticks"] > 0
    assert all(0.0 <= v["val_pairwise_acc"] <= 1.0 for v in per_task.values())
    assert main(["train-prm", "--synthetic", "--preset", "tiny", "--out", str(out), "--set", "hidden_sise=3"]) == 2


@pytest.mark.parametrize("lambda_expert,reward_form", [(0.0, "head"), (1.0, "head"), (1.0, "estimate")])
def test_the_prefix_cached_training_path_has_the_full_forwards_loss_and_gradients(tiny_config, lambda_expert,
                                                                                 reward_form):
    """Training runs each observation's prefix once and its K candidates on the suffix path (share_prefix):
    the same loss and the same gradient for every parameter as the full per-candidate forward, fp32, with and
    without the auxiliary expert head, and with the reward measured from its estimate."""
    import dataclasses

    from prm_helpers import sharpen

    from rover_drake.verifiers.prm.losses import expert_loss, total_loss
    from rover_drake.verifiers.prm.sampling import direction_targets, rmse_to_expert, sample_anchor_tuples

    torch.manual_seed(0)
    config = dataclasses.replace(tiny_config, lambda_expert=lambda_expert, reward_form=reward_form)
    model = sharpen(RoVerPrm(config, device="cpu")).eval()  # eval: no dropout, so both paths are one function
    assert (model.expert_head is not None) == (lambda_expert > 0)
    obs = [make_obs(config, seed=s) for s in range(3)]
    batch = {k: np.stack([o[k] for o in obs]) for k in ("overhead", "wrist", "state")}
    batch["instruction"] = [o["instruction"] for o in obs]
    expert = torch.tensor(np.random.default_rng(0).uniform(-0.5, 0.5, (3, 7)), dtype=torch.float32)
    tup = sample_anchor_tuples(expert, generator=torch.Generator().manual_seed(0))
    grads, losses, estimates = [], [], []
    for share in (False, True):
        model.zero_grad(set_to_none=True)
        out = model(batch, tup.actions, share_prefix=share, return_expert=lambda_expert > 0)
        r, d = out[0], out[1]
        loss = total_loss(r, d, rmse_to_expert(expert, tup.actions), direction_targets(expert, tup.actions),
                          1.0, 1.0)["loss"]
        if lambda_expert > 0:
            assert out[2].shape == (3, 6)
            estimates.append(out[2].detach())
            loss = loss + lambda_expert * expert_loss(out[2], expert[:, :6])
        loss.backward()
        losses.append(float(loss))
        grads.append({n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None})
    assert abs(losses[0] - losses[1]) < 1e-5 * max(1.0, abs(losses[0])) and losses[0] > 0  # fp32: relative when large
    assert grads[0].keys() == grads[1].keys() and len(grads[0]) > 20
    assert any(n.startswith("expert_head") for n in grads[0]) == (lambda_expert > 0)
    assert ("estimate_log_tau" in grads[0]) == (reward_form == "estimate")
    # each parameter's gradient agrees to fp32 rounding relative to its own size (the "estimate" form's are large)
    worst = max(float((grads[0][n] - grads[1][n]).abs().max() / (1 + grads[0][n].abs().max())) for n in grads[0])
    assert worst < 1e-5, worst
    assert max(float(g.abs().max()) for g in grads[0].values()) > 1e-3  # the gradients are not all ~0
    if lambda_expert > 0:
        assert torch.allclose(estimates[0], estimates[1], atol=1e-5)
        assert float(estimates[0].std(0).max()) > 1e-4  # the estimate depends on the observation


def test_the_auxiliary_expert_head_learns_the_expert_and_is_logged(tmp_path):
    """lambda_expert > 0: the prefix's expert estimate approaches the synthetic expert (a function of the state),
    and both its loss and its validation error are logged."""
    torch.manual_seed(0)
    cfg = PrmConfig.preset("tiny", epochs=3, batch_size=64, lr=4e-3, resampler_latents=1, lambda_expert=1.0)
    data = synthetic_steps(3000, image_size=cfg.image_size, seed=1)
    train, val = data.split_by_episode(0.1, seed=0)
    res = train_prm(cfg, train, val.subset(np.arange(100)), out_dir=tmp_path, progress=False,
                    max_steps_per_epoch=40)
    first, last = res.history[0], res.history[-1]
    assert "train_loss_expert" in last and "val_expert_error" in last
    assert last["val_expert_error"] < 0.7 * first["val_expert_error"], res.history
    loaded = RoVerPrm.from_pretrained(tmp_path / "final", device="cpu")
    assert loaded.expert_head is not None  # the head is saved and found again by the config


def test_fine_tuning_starts_from_the_given_checkpoint(trained, tmp_path):
    """`init_from`: a fresh run whose first weights are the checkpoint's (no step taken = the same weights), with
    the checkpoint's config and new training settings; a network of another shape is refused by name."""
    import dataclasses

    from rover_drake.cli import main

    result, val = trained
    start = result.out_dir / "final"
    cfg = dataclasses.replace(PrmConfig.load(start / "config.json"), lr=1e-4, epochs=1)
    tuned = train_prm(cfg, val, val, out_dir=tmp_path / "tuned", progress=False, max_steps_per_epoch=0,
                      init_from=start)
    a, b = result.model.state_dict(), tuned.model.state_dict()
    assert all(torch.equal(a[k].cpu(), b[k].cpu()) for k in a)
    moved = train_prm(cfg, val, val, progress=False, max_steps_per_epoch=2, init_from=start)
    assert any(not torch.equal(a[k].cpu(), moved.model.state_dict()[k].cpu()) for k in a)
    with pytest.raises(CheckpointError, match="init-from"):
        train_prm(dataclasses.replace(cfg, hidden_size=cfg.hidden_size * 2), val, val, progress=False,
                  max_steps_per_epoch=0, init_from=start)
    # the CLI takes the checkpoint's network and overrides only what it is told
    out = tmp_path / "cli"
    assert main(["train-prm", "--synthetic", "--synthetic-size", "200", "--init-from", str(start), "--epochs", "1",
                 "--lr", "1e-4", "--out", str(out), "--set", "batch_size=64"]) == 0
    saved = PrmConfig.load(out / "final" / "config.json")
    assert (saved.hidden_size, saved.lr, saved.k_adapt, saved.epochs) == (cfg.hidden_size, 1e-4, 1.0, 1)
