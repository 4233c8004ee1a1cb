"""Diffusion Policy base: protocol and shapes, a known-answer overfit, rng determinism, checkpoints, bad inputs,
and the training loop's windows and exact resume. One tiny model is trained once for the whole module."""

import json

import numpy as np
import pytest
import torch

from rover_drake.policies import as_chunks, check_policy
from rover_drake.policies.diffusion import DiffusionConfig, DiffusionModel, DiffusionPolicy
from rover_drake.policies.diffusion.modeling_diffusion import prepare_images, random_shift, resize_images
from rover_drake.policies.diffusion.policy_diffusion import finite_clipped
from rover_drake.policies.diffusion.train import train_policy, validation_loss, window_data_from_arrays
from rover_drake.checkpoints import CheckpointError
from rover_drake.tasks import get_task

torch.set_num_threads(1)
L = 10  # ticks per synthetic episode


def synthetic_episodes(num=2, size=32, varying=True):
    """Episodes told apart by instruction, image colour and state, with a different action at every tick
    (`varying`) or one action per episode."""
    eps = []
    for e in range(num):
        t = np.arange(L)
        c = (0.6, -0.6, 0.3, -0.3)[e]
        act = np.zeros((L, 7), np.float32)
        act[:, 0], act[:, 1] = c, -c / 2
        act[:, 2] = 0.2 * (1 if e % 2 else -1)
        act[:, 6] = 1.0 if e % 2 else -1.0
        if varying:
            act[:, 0], act[:, 1] = c * np.cos(t / 4), c * np.sin(t / 4)
        state = np.zeros((L, 8), np.float32)
        state[:, 0], state[:, 1], state[:, 3], state[:, 6] = 0.05 * t, 0.1 * e, np.pi - 0.01, 1.0
        img = np.zeros((L, size, size, 3), np.uint8)
        img[..., e % 3] = 200
        eps.append(dict(overhead=img, wrist=img[:, ::-1].copy(), state=state, action=act,
                        instruction=f"do task number {e}", task="pick_place", condition="seen"))
    return eps


def history_obs(ep, t, to=2):
    ticks = [max(t - to + 1 + i, 0) for i in range(to)]  # oldest first; the first tick repeated at the start
    obs = {k: np.stack([ep[k][i] for i in ticks]) for k in ("overhead", "wrist", "state")}
    obs["instruction"] = ep["instruction"]
    return obs


@pytest.fixture(scope="module")
def untrained():
    torch.manual_seed(0)
    return DiffusionPolicy(DiffusionConfig.preset("tiny"), device="cpu")


@pytest.fixture(scope="module")
def overfit():
    """A tiny DP trained to memorize two episodes (100 epochs of one step over all 20 windows). 16 px images (the
    frames are one colour each) cost a third less than 32 px and learn the same; the per-epoch validation loss,
    logged only, runs on two windows. One U-Net level (no down/up-sampling; the two-level form is tested for shapes,
    the time-major path and checkpoints elsewhere in this module) learns the windows in fewer, cheaper steps
    (measured on one core: loss ratio 14.6 after 100 epochs in 21 s, against 17.3 after 160 in 39 s with two levels;
    15.5-15.7 with other training seeds)."""
    config = DiffusionConfig.preset("tiny", epochs=100, batch_size=64, image_size=16, down_dims=(32,))
    episodes = synthetic_episodes()
    data = window_data_from_arrays(episodes, config)
    torch.manual_seed(0)
    before = DiffusionModel(config, device="cpu")
    before.set_normalization(data.action, data.state)
    loss_before = validation_loss(before, data, 64)
    two_ticks = window_data_from_arrays([{k: v[:2] if isinstance(v, np.ndarray) else v
                                          for k, v in episodes[0].items()}], config)
    result = train_policy(config, data, two_ticks, progress=False, device="cpu")
    return result, data, loss_before


def test_protocol_and_shapes(untrained):
    pol = untrained
    check_policy(pol)
    assert pol.frame == "world" and pol.chunk_length == 4 and pol.n_obs_steps == 2
    ep = synthetic_episodes(1, size=128)[0]  # the cameras' native size, resized inside
    a = pol.predict_action(history_obs(ep, 3), 5, np.random.default_rng(0))
    assert a.shape == (5, 4, 7) and a.dtype == np.float64
    assert np.all(np.isfinite(a)) and np.abs(a).max() <= 1.0
    assert as_chunks(a, 5, pol.chunk_length).shape == (5, 4, 7)
    # The single-step form is the history with the observation repeated.
    single = {"overhead": ep["overhead"][3], "wrist": ep["wrist"][3], "state": ep["state"][3],
              "instruction": ep["instruction"]}
    repeated = {k: np.stack([v, v]) for k, v in single.items() if k != "instruction"}
    repeated["instruction"] = ep["instruction"]
    np.testing.assert_array_equal(pol.predict_action(single, 3, np.random.default_rng(1)),
                                  pol.predict_action(repeated, 3, np.random.default_rng(1)))


def test_action_steps_is_an_inference_choice(untrained):
    """Ta chosen at load time: the same weights and noise give the same chunk, cut to Ta actions."""
    ep = synthetic_episodes(1, size=128)[0]
    obs = history_obs(ep, 3)
    long = untrained.predict_action(obs, 3, np.random.default_rng(5))
    short = untrained.with_action_steps(2)
    assert short.chunk_length == 2 and untrained.chunk_length == 4 and short.model is untrained.model
    np.testing.assert_array_equal(short.predict_action(obs, 3, np.random.default_rng(5)), long[:, :2])
    cfg = untrained.config
    longest = cfg.horizon - cfg.n_obs_steps + 1
    assert untrained.with_action_steps(longest).predict_action(obs, 1, np.random.default_rng(0)).shape == \
        (1, longest, 7)
    for bad in (0, longest + 1, 2.5, True):
        with pytest.raises(ValueError, match="action_steps must be an integer in"):
            untrained.with_action_steps(bad)
    from rover_drake.rollout.settings import LoopSettings

    with pytest.raises(ValueError, match="action_steps applies to the Diffusion Policy"):
        LoopSettings(policy="scripted", action_steps=4)


def test_overfits_a_known_answer(overfit):
    result, data, loss_before = overfit
    loss_after = validation_loss(result.model, data, 64)
    assert loss_after < loss_before / 10, (loss_before, loss_after)
    pol = result.policy
    # Known answer: every sampled chunk is (close to) one of the 20 training chunks. Matching the chunk of the
    # very window it was conditioned on needs more steps than a one-core unit test can afford (measured: mean
    # error to the own chunk 0.127 after these 100 steps, 0.29 untrained), so that is only checked loosely.
    _, _, _, actions = data.batch(np.arange(len(data)))
    chunks = actions[:, 1:1 + pol.chunk_length].numpy()  # [W, Ta, 7], from index To-1
    with torch.random.fork_rng():  # the chance-level baseline is the same whatever ran before
        torch.manual_seed(0)
        fresh = DiffusionModel(result.model.config, device="cpu")
    fresh.load_state_dict({k: v for k, v in fresh.state_dict().items()} | {
        k: v for k, v in result.model.state_dict().items() if k.startswith(("action_", "state_"))})

    def errors(policy):
        nearest, own = [], []
        for e, ep in enumerate(synthetic_episodes()):
            for t in range(0, L - 1, 2):
                a = policy.predict_action(history_obs(ep, t), 4, np.random.default_rng(e * 100 + t))
                target = ep["action"][np.clip(np.arange(t, t + policy.chunk_length), 0, L - 1)]
                own.append(np.abs(a - target[None]).mean())
                nearest += [np.abs(c[None] - chunks).mean(axis=(1, 2)).min() for c in a]
        return np.mean(nearest), np.mean(own)

    nearest, own = errors(pol)
    nearest0, own0 = errors(DiffusionPolicy(fresh))  # untrained, same normalization: the chance level
    assert nearest < 0.2 and nearest < 0.6 * nearest0, (nearest, nearest0)  # measured 0.109 vs 0.237
    assert own < 0.35 and own < own0, (own, own0)


def test_proposals_differ_and_same_seed_repeats(overfit):
    pol = overfit[0].policy
    obs = history_obs(synthetic_episodes()[0], 4)
    a = pol.predict_action(obs, 6, np.random.default_rng(7))
    b = pol.predict_action(obs, 6, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    flat = a.reshape(6, -1)
    gaps = [np.abs(flat[i] - flat[j]).max() for i in range(6) for j in range(i + 1, 6)]
    assert min(gaps) > 1e-6
    assert not np.array_equal(a, pol.predict_action(obs, 6, np.random.default_rng(8)))


def test_checkpoint_round_trip_and_clear_errors(overfit, tmp_path):
    pol = overfit[0].policy
    folder = pol.save_pretrained(tmp_path / "dp")
    assert (folder / "model.safetensors").stat().st_size < 50e6
    back = DiffusionPolicy.from_pretrained(folder, device="cpu")
    obs = history_obs(synthetic_episodes()[1], 5)
    np.testing.assert_array_equal(pol.predict_action(obs, 3, np.random.default_rng(3)),
                                  back.predict_action(obs, 3, np.random.default_rng(3)))
    torch.testing.assert_close(back.model.action_min, pol.model.action_min)  # normalization travels along

    # The shipped form: weights in fp16 (half the bytes), normalization kept in fp32, loaded back as fp32.
    half = pol.save_pretrained(tmp_path / "dp16", weights_dtype=torch.float16)
    from safetensors.torch import load_file

    stored = load_file(str(half / "model.safetensors"))
    assert {k for k, v in stored.items() if v.dtype == torch.float32} == set(DiffusionModel.NORMALIZATION_KEYS)
    assert (half / "model.safetensors").stat().st_size < 0.6 * (folder / "model.safetensors").stat().st_size
    back16 = DiffusionPolicy.from_pretrained(half, device="cpu")
    assert all(p.dtype == torch.float32 for p in back16.model.parameters())
    assert torch.equal(back16.model.action_max, pol.model.action_max)
    a32 = pol.predict_action(obs, 3, np.random.default_rng(3))
    a16 = back16.predict_action(obs, 3, np.random.default_rng(3))
    assert 0 < np.abs(a16 - a32).max() < 0.05, np.abs(a16 - a32).max()
    with pytest.raises(ValueError, match="weights_dtype must be"):
        pol.save_pretrained(tmp_path / "bad", weights_dtype=torch.int8)

    cfg = json.loads((folder / "config.json").read_text())
    cfg["down_dims"] = [16, 32]
    (tmp_path / "mismatch").mkdir()
    (tmp_path / "mismatch" / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "mismatch" / "model.safetensors").write_bytes((folder / "model.safetensors").read_bytes())
    with pytest.raises(CheckpointError, match="do not match config.json"):
        DiffusionPolicy.from_pretrained(tmp_path / "mismatch")
    raw = (folder / "model.safetensors").read_bytes()
    (folder / "model.safetensors").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        DiffusionPolicy.from_pretrained(folder)
    with pytest.raises(FileNotFoundError, match="checkpoint folder not found"):
        DiffusionPolicy.from_pretrained(tmp_path / "nowhere")


def _bad(obs, **change):
    out = dict(obs)
    out.update(change)
    return out


def test_bad_inputs_raise_clear_value_errors(untrained):
    obs = history_obs(synthetic_episodes(1)[0], 2)
    rng = np.random.default_rng(0)
    cases = [
        (_bad(obs, overhead=obs["overhead"].astype(np.float32)), "dtype float32"),
        (_bad(obs, wrist=obs["wrist"][:1]), r"\[2, H, W, 3\]"),
        (_bad(obs, overhead=obs["overhead"][..., :2]), "shape"),
        (_bad(obs, state=obs["state"][0]), r"\[2, 8\]"),
        (_bad(obs, overhead=obs["overhead"][0]), "single images or both histories"),
        (_bad(obs, instruction=3), "must be a str"),
        (_bad(obs, state=np.full((2, 8), np.nan, np.float32)), "NaN"),
        ({k: v for k, v in obs.items() if k != "wrist"}, "missing"),
    ]
    for bad, message in cases:
        with pytest.raises(ValueError, match=message):
            untrained.predict_action(bad, 2, rng)
    with pytest.raises(ValueError, match="n must be"):
        untrained.predict_action(obs, 0, rng)
    with pytest.raises(ValueError, match="numpy.random.Generator"):
        untrained.predict_action(obs, 2, 0)


def test_non_finite_proposals_are_repaired_or_raise():
    chunk = np.array([[[0.5] * 7], [[np.nan] * 7], [[2.0] * 7]])  # [3, 1, 7]
    out = finite_clipped(chunk)
    np.testing.assert_allclose(out[1], 0.75)  # the mean of the clipped finite ones
    assert out.max() == 1.0
    with pytest.raises(FloatingPointError):
        finite_clipped(np.full((2, 1, 7), np.inf))


def test_random_shift_is_shared_by_the_frames_of_a_window():
    # Independent shifts of up to 4 px per frame would bury the 1-2 px of motion between the To frames.
    rng = np.random.default_rng(0)
    frames = torch.from_numpy(rng.uniform(-1, 1, (6, 1, 3, 16, 16)).astype(np.float32))
    images = frames.expand(6, 2, 3, 16, 16).reshape(12, 3, 16, 16)  # 6 windows of 2 identical frames
    out = random_shift(images, 3, torch.Generator().manual_seed(1), group=2).view(6, 2, 3, 16, 16)
    assert torch.equal(out[:, 0], out[:, 1])
    assert not torch.equal(out[:, 0], frames[:, 0])  # shifted, for some window
    padded = torch.nn.functional.pad(frames[:, 0], (3, 3, 3, 3), mode="replicate")
    for w in range(6):  # each is a crop of the padded image
        assert any(torch.equal(out[w, 0], padded[w, :, i:i + 16, j:j + 16]) for i in range(7) for j in range(7))
    with pytest.raises(ValueError, match="groups of 4"):
        random_shift(images[:10], 3, torch.Generator(), group=4)
    # the model's augmentation shares it too: identical frames and states give identical per-frame features
    model = DiffusionModel(DiffusionConfig.preset("tiny", random_shift=3))
    b, to = 4, model.config.n_obs_steps
    img = {cam: torch.from_numpy(rng.integers(0, 256, (b, 1, 32, 32, 3), dtype=np.uint8)).expand(b, to, 32, 32, 3)
           for cam in ("overhead", "wrist")}
    state = torch.zeros(b, to, 8)
    with torch.no_grad():
        cond = model.encode_observations(img, state, ["press the red button"] * b,
                                         generator=torch.Generator().manual_seed(2), augment=True)
        plain = model.encode_observations(img, state, ["press the red button"] * b)
    text = model.text(["press the red button"] * b).shape[-1]
    per_frame = cond[:, :-text].reshape(b, to, -1)
    assert torch.equal(per_frame[:, 0], per_frame[:, 1])
    assert not torch.equal(cond, plain)


def test_windows_pad_with_the_first_obs_and_last_action():
    config = DiffusionConfig.preset("tiny")  # To=2, horizon 8, Ta=4
    data = window_data_from_arrays(synthetic_episodes(1, varying=True), config)
    # one window per tick as the current observation (index To-1): starts from -(To-1) to L - To
    assert [s for _, s in data.windows] == list(range(-1, L - 2 + 1))
    images, state, text, actions = data.batch([0, len(data) - 1])
    ep = synthetic_episodes(1, varying=True)[0]
    np.testing.assert_array_equal(state[0].numpy(), ep["state"][[0, 0]])
    np.testing.assert_array_equal(actions[0].numpy(), ep["action"][[0, 0, 1, 2, 3, 4, 5, 6]])
    np.testing.assert_array_equal(state[1].numpy(), ep["state"][[8, 9]])  # the last tick is a current obs
    np.testing.assert_array_equal(actions[1].numpy(), ep["action"][[8, 9, 9, 9, 9, 9, 9, 9]])
    assert images["overhead"].shape == (2, 2, 32, 32, 3) and text == [ep["instruction"]] * 2
    train, val = window_data_from_arrays(synthetic_episodes(4), config).split_by_episode(0.25, seed=0)
    assert (train.num_episodes, val.num_episodes) == (3, 1)
    assert not set(val.instructions) & set(train.instructions)


def test_training_resume_is_exact(tmp_path, saved_figures):
    config = DiffusionConfig.preset("tiny", epochs=2, batch_size=8, train_noise_samples=2)
    data = window_data_from_arrays(synthetic_episodes(2), config)
    train, val = data.split_by_episode(0.5, seed=0)
    kw = dict(progress=False, device="cpu", max_steps_per_epoch=2)
    full = train_policy(config, train, val, out_dir=tmp_path / "full", **kw)
    train_policy(DiffusionConfig.preset("tiny", epochs=1, batch_size=8, train_noise_samples=2), train, val,
                 out_dir=tmp_path / "part", **kw)
    resumed = train_policy(config, train, val, out_dir=tmp_path / "part", resume=True, **kw)
    for (name, a), b in zip(full.model.state_dict().items(), resumed.model.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
    rows = [json.loads(line) for line in (tmp_path / "part" / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [1, 2]
    assert {"train_loss", "val_loss", "lr", "epoch_s", "step_s"} <= set(rows[-1])
    assert (tmp_path / "part" / "curves.png").stat().st_size > 1000
    # the resumed run's curves plot metrics.jsonl, the epoch before the interruption included
    fig = saved_figures["curves.tmp.png"]
    for ax, key in ((fig.axes[0], "train_loss"), (fig.axes[0], "val_loss"), (fig.axes[1], None)):
        line = next(ln for ln in ax.lines if key is None or ln.get_label() == key)
        assert list(line.get_xdata()) == [1, 2] and list(line.get_ydata()) == [r[key or "lr"] for r in rows], key
    DiffusionPolicy.from_pretrained(tmp_path / "part" / "final", device="cpu")


def test_init_from_warm_starts_a_new_schedule(tmp_path):
    """`init_from` loads the source run's weights (a zero-epoch warm start equals them) and refuses a different
    architecture or a resume at the same time."""
    config = DiffusionConfig.preset("tiny", epochs=1, batch_size=8, train_noise_samples=2)
    train, val = window_data_from_arrays(synthetic_episodes(2), config).split_by_episode(0.5, seed=0)
    kw = dict(progress=False, device="cpu", max_steps_per_epoch=2)
    src = train_policy(config, train, val, out_dir=tmp_path / "src", **kw)
    other = DiffusionConfig.preset("tiny", epochs=1, batch_size=8, train_noise_samples=2, seed=7)
    zero = dict(kw, max_steps_per_epoch=0)  # no optimizer step: the model is what was loaded
    same = train_policy(other, train, val, init_from=tmp_path / "src" / "last", **zero)
    for (name, a), b in zip(src.model.state_dict().items(), same.model.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
    fresh = train_policy(other, train, val, **zero)
    assert any(not torch.equal(a, b) for a, b in zip(src.model.state_dict().values(),
                                                      fresh.model.state_dict().values()))
    wider = DiffusionConfig.preset("tiny", epochs=1, batch_size=8, down_dims=(16, 32))
    with pytest.raises(CheckpointError, match=r"online\.safetensors do not match config\.json: \d+ with wrong shapes "
                                              r"\(e\.g\. \['unet\.down\.0"):
        train_policy(wider, train, val, init_from=tmp_path / "src" / "last", **kw)
    # a new instruction encoder over the trained rest: the text module starts fresh, everything else is loaded
    words_cfg = DiffusionConfig.preset("tiny", epochs=1, batch_size=8, train_noise_samples=2, text_encoder="words")
    with pytest.raises(CheckpointError, match=r"do not match config\.json: \d+ missing \(e\.g\. \['text\.blocks.*"
                                              r"\d+ unexpected \(e\.g\. \['text\.conv"):
        train_policy(words_cfg, train, val, init_from=tmp_path / "src" / "last", **zero)
    mixed = train_policy(words_cfg, train, val, init_from=tmp_path / "src" / "last", init_fresh=["text."], **zero)
    src_sd, mixed_sd = src.model.state_dict(), mixed.model.state_dict()
    assert all(torch.equal(v, src_sd[k]) for k, v in mixed_sd.items() if not k.startswith("text."))
    assert mixed_sd["text.embedding.weight"].shape[0] == 64 + 2  # the word buckets, not the source's bytes
    assert mixed.model.config.text_encoder == "words"
    with pytest.raises(ValueError, match="one of them"):
        train_policy(config, train, val, out_dir=tmp_path / "src", resume=True, init_from=tmp_path / "src" / "last",
                     **kw)


def test_dp_runs_as_the_base_policy_of_the_loop_with_its_history(untrained):
    """In the station's loop: PolicySystem hands the DP its two-step history; chunks run step by step."""
    from rover_drake.rollout import run_episode
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task

    calls = []
    real = untrained.predict_action

    def spy(obs, n, rng):
        calls.append(obs["state"].copy())
        return real(obs, n, rng)

    untrained.predict_action = spy
    try:
        task = get_task("push_button")
        loop = build_loop(task, task.sample_scene(0, "seen"), policy=untrained, rover=False)
        result = run_episode(loop, seed=0, max_steps=untrained.chunk_length + 1)
    finally:
        del untrained.predict_action
    assert result.steps == untrained.chunk_length + 1
    assert len(calls) >= 2  # tick 0 and the tick after the first chunk re-plan
    assert calls[0].shape == (2, 8)
    np.testing.assert_array_equal(calls[0][0], calls[0][1])  # the first observation stands in for the missing one
    assert not np.array_equal(calls[1][0], calls[1][1])  # later: the previous tick and this one


def test_word_instruction_encoder_learns_which_colour_plays_which_role():
    """The object is named by colour and its role by word order ("the red bowl into the blue bowl"): a word
    encoder + linear learns the moved bowl's colour over all ordered pairs; ids are process-independent."""
    from rover_drake.policies.diffusion.modeling_diffusion import WordInstructionEncoder, word_ids

    colours = ["red", "green", "blue", "yellow"]
    texts = [f"put the {a} bowl into the {b} bowl" for a in colours for b in colours if a != b]
    target = torch.tensor([colours.index(t.split()[2]) for t in texts])
    ids = word_ids(texts[:1], 512, 24)
    assert ids[0, 0] == 513 and ids[0, 1:9].tolist() == [__import__("zlib").crc32(w.encode()) % 512 + 1
                                                          for w in texts[0].split()] and ids[0, 9:].sum() == 0
    torch.manual_seed(0)
    cfg = DiffusionConfig.preset("tiny")
    enc = WordInstructionEncoder(cfg)
    head = torch.nn.Linear(cfg.text_embed_dim, len(colours))
    opt = torch.optim.Adam([*enc.parameters(), *head.parameters()], lr=1e-2)
    for _ in range(150):
        loss = torch.nn.functional.cross_entropy(head(enc(texts)), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert (head(enc(texts)).argmax(1) == target).all()
    with pytest.raises(ValueError, match="must be a str"):
        enc([3])


def _two_blob_images(n, gen):
    """`[n, 3, 32, 32]` images with a red and a blue 6 px square at random places, which one is named, and the
    named square's corner scaled to [-1, 1]."""
    img = torch.full((n, 3, 32, 32), -1.0)
    pos = torch.randint(0, 26, (n, 2, 2), generator=gen)  # [n, square, (row, col)]
    for i in range(n):
        for b in range(2):
            r, c = pos[i, b].tolist()
            img[i, 2 * b, r:r + 6, c:c + 6] = 1.0  # square 0 in the red channel, square 1 in the blue
    named = torch.randint(0, 2, (n,), generator=gen)
    return img, named, pos[torch.arange(n), named].float() / 13 - 1


@pytest.mark.parametrize("film", [False, True])
def test_instruction_film_lets_the_keypoints_follow_the_named_object(film):
    """Regress the named square's place from [image features, instruction feature] with a linear head. Without
    FiLM the image features cannot depend on the instruction, so a linear head cannot choose between the squares
    (the error stays near the squares' spread); with FiLM the encoder learns it within 50 steps (measured: 0.009
    with FiLM, 0.20 without)."""
    from rover_drake.policies.diffusion.modeling_diffusion import ResNet18Encoder

    torch.manual_seed(0)
    cfg = DiffusionConfig.preset("tiny", image_film=film)
    enc, emb = ResNet18Encoder(cfg), torch.nn.Embedding(2, cfg.text_embed_dim)
    head = torch.nn.Linear(cfg.image_feature_dim + cfg.text_embed_dim, 2)
    opt = torch.optim.Adam([*enc.parameters(), *emb.parameters(), *head.parameters()], lr=3e-3)
    gen = torch.Generator().manual_seed(0)
    (x, named, y), (xv, named_v, yv) = _two_blob_images(512, gen), _two_blob_images(128, gen)

    def predict(images, which):
        t = emb(which)
        return head(torch.cat([enc(images, t if film else None), t], dim=1))

    for _ in range(50):
        i = torch.randint(0, 512, (64,), generator=gen)
        loss = ((predict(x[i], named[i]) - y[i]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        err = ((predict(xv, named_v) - yv) ** 2).mean().item()
    assert (err < 0.02) if film else (err > 0.1), err
    if film:
        with pytest.raises(ValueError, match="FiLM-conditioned"):
            enc(xv)


def test_image_film_starts_as_the_identity_over_a_warm_start(tmp_path):
    """A FiLM-conditioned model warm-started from a run without FiLM (its FiLM layers kept fresh) encodes every
    observation exactly as the source did, so the warm start begins from the trained policy."""
    config = DiffusionConfig.preset("tiny", epochs=1, batch_size=8, train_noise_samples=2)
    train, val = window_data_from_arrays(synthetic_episodes(2), config).split_by_episode(0.5, seed=0)
    kw = dict(progress=False, device="cpu", max_steps_per_epoch=2)
    src = train_policy(config, train, val, out_dir=tmp_path / "src", **kw)
    film_cfg = DiffusionConfig.preset("tiny", epochs=1, batch_size=8, train_noise_samples=2, image_film=True)
    fresh = ["encoders.overhead.film", "encoders.wrist.film"]
    with pytest.raises(CheckpointError, match=r"do not match config\.json: \d+ missing \(e\.g\. "
                                              r"\['encoders\.overhead\.film\."):
        train_policy(film_cfg, train, val, init_from=tmp_path / "src" / "last", max_steps_per_epoch=0,
                     progress=False, device="cpu")
    warm = train_policy(film_cfg, train, val, init_from=tmp_path / "src" / "last", init_fresh=fresh,
                        progress=False, device="cpu", max_steps_per_epoch=0)
    assert any(k.startswith("encoders.wrist.film.3.") for k in warm.model.state_dict())
    ep = synthetic_episodes(2)[1]
    obs = history_obs(ep, 4)
    images = {cam: torch.from_numpy(obs[cam])[None] for cam in ("overhead", "wrist")}
    state = torch.from_numpy(obs["state"])[None]
    src.model.eval(), warm.model.eval()
    with torch.no_grad():
        a = src.model.encode_observations(images, state, [obs["instruction"]])
        b = warm.model.encode_observations(images, state, [obs["instruction"]])
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    with pytest.raises(ValueError, match="image_film"):
        DiffusionConfig.preset("tiny", image_film="yes")


def test_grounding_targets_name_the_object_and_its_place():
    from rover_drake.policies.diffusion.modeling_diffusion import grounding_targets

    scene = {"objects": [{"name": "block_0", "position": [0.56, -0.26, 0.77]},
                         {"name": "block_1", "position": [0.40, -0.30, 0.77]},
                         {"name": "square_1", "position": [0.46, -0.16, 0.75], "fixed": True}],
             "target": {"object": "block_0", "place": "square_1"}}
    targets = grounding_targets(scene)
    np.testing.assert_allclose(targets, [1.0, 0.0, 0.0, 1.0], atol=1e-6)  # 10 cm per unit around (0.46, -0.26)
    button = {"objects": [{"name": "panel_0", "position": [0.36, -0.36, 0.8], "fixed": True}],
              "target": {"object": "panel_0"}}
    targets = grounding_targets(button)
    np.testing.assert_allclose(targets[:2], targets[2:])
    with pytest.raises(ValueError, match="not in the scene"):
        grounding_targets(dict(scene, target={"object": "block_9"}))


def test_start_windows_fill_their_share_of_every_batch():
    from rover_drake.policies.diffusion.train import epoch_order

    config = DiffusionConfig.preset("tiny", start_window_fraction=0.25)
    data = window_data_from_arrays(synthetic_episodes(3), config)
    firsts = data.first_windows()
    assert len(firsts) == 3 and (data.windows[firsts, 1] == -(config.n_obs_steps - 1)).all()
    order = epoch_order(config, 0, len(data), 8, 3, firsts).reshape(3, 8)
    assert np.isin(order[:, 6:], firsts).all()  # round(0.25 * 8) = 2 per batch
    plain = epoch_order(DiffusionConfig.preset("tiny"), 0, len(data), 8, 3, firsts)
    assert sorted(plain) == list(range(len(data)))  # 0: a plain permutation
    np.testing.assert_array_equal(order.reshape(-1)[:6], plain[:6])  # the same seeded permutation underneath
    with pytest.raises(ValueError, match="start_window_fraction"):
        DiffusionConfig.preset("tiny", start_window_fraction=1.0)


def test_grounding_loss_is_added_logged_and_learned():
    """With grounding_weight the loss is diffusion + weight x the masked head error, the log reports both and the
    validation error in cm, and the head's error falls in training; data without targets is refused."""
    eps = synthetic_episodes(2)
    for e, ep in enumerate(eps):  # each episode names a place of its own
        ep["grounding"] = np.float32([0.5, -0.5, 1.0 - 2 * e, 0.3])
    config = DiffusionConfig.preset("tiny", epochs=4, batch_size=16, image_film=True, grounding_weight=2.0,
                                    start_window_fraction=0.25)
    data = window_data_from_arrays(eps, config)
    _, mask = data.grounding_batch(range(len(data)))
    # only the first tick counts: there nothing but the words says which object is meant
    assert mask.shape == (len(data),) and np.flatnonzero(mask.numpy()).tolist() == data.first_windows().tolist()
    assert data.subset([1]).grounding.tolist() == [eps[1]["grounding"].tolist()]
    torch.manual_seed(0)
    model = DiffusionModel(config, device="cpu")
    images, state, text, actions = data.batch(range(8))
    parts = {}
    gen = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    total = model.compute_loss(images, state, text, actions, generator=gen(), grounding=data.grounding_batch(range(8)),
                               parts=parts)
    alone = model.compute_loss(images, state, text, actions, generator=gen())
    assert parts["diffusion"] == pytest.approx(float(alone.detach()), rel=1e-6)
    assert float(total.detach()) == pytest.approx(parts["diffusion"] + 2.0 * parts["grounding"], rel=1e-5)
    result = train_policy(config, data, data.subset([0, 1]), progress=False, device="cpu")
    rows = result.history
    assert rows[-1]["train_grounding_loss"] < 0.5 * rows[0]["train_grounding_loss"]
    assert rows[-1]["val_place_error_cm"] < rows[0]["val_place_error_cm"] and "val_object_error_cm" in rows[-1]
    bare = window_data_from_arrays(synthetic_episodes(2), config)
    with pytest.raises(ValueError, match="grounding targets"):
        train_policy(config, bare, bare, progress=False, device="cpu")
    with pytest.raises(ValueError, match="needs image_film"):
        DiffusionConfig.preset("tiny", grounding_weight=1.0)


def test_counterfactual_grounding_teaches_the_head_the_other_words():
    """With grounding_counterfactual every first frame is also trained under the rewritten instruction, with the
    other object's targets: the head learns targets that only those words carry, and a run without it does not."""
    from rover_drake.policies.diffusion.train import counterfactual_targets

    eps = synthetic_episodes(2)
    for e, ep in enumerate(eps):
        ep["grounding"] = np.float32([0.5, -0.5, 1.0 - 2 * e, 0.3])
        ep["counterfactual"] = (f"now do the other number {e}", np.float32([-1.5 + 3 * e, 1.5, 1.0 - 2 * e, 0.3]))
    eps[1]["counterfactual"] = None  # an episode without one (push_button, stack_bowls) is skipped
    common = dict(epochs=4, batch_size=16, image_film=True, grounding_weight=2.0, start_window_fraction=0.5)
    config = DiffusionConfig.preset("tiny", grounding_counterfactual=True, **common)
    data = window_data_from_arrays(eps, config)
    firsts = data.first_windows()
    keep, texts, targets = data.counterfactual_batch(np.arange(len(data)))
    assert keep.tolist() == [firsts[0]] and texts == ["now do the other number 0"]
    assert targets.numpy().tolist() == [eps[0]["counterfactual"][1].tolist()]
    assert data.counterfactual_batch(np.arange(1, len(data))) is None  # no first window of episode 0
    assert data.subset([1, 0]).counterfactual == ["", "now do the other number 0"]

    def cf_error(cfg):
        torch.manual_seed(0)
        result = train_policy(cfg, window_data_from_arrays(eps, cfg), data.subset([0]), progress=False, device="cpu")
        model = result.model.eval()
        images, state, _, _ = data.batch(firsts[:1])
        with torch.no_grad():
            pred = model.predict_grounding(model.encode_observations(images, state, texts))
        return float(((pred - targets) ** 2).mean()), result.history

    with_cf, rows = cf_error(config)
    without, _ = cf_error(DiffusionConfig.preset("tiny", **common))
    assert rows[-1]["train_counterfactual_grounding_loss"] > 0
    assert with_cf < 0.5 * without, (with_cf, without)
    # a real scene: the other block named, its start xy the object target, the place kept
    scene = get_task("pick_place").sample_scene(3).to_dict()
    text, g = counterfactual_targets("pick_place", scene)
    other = next(o for o in scene["objects"] if o["kind"] == "block" and o["name"] != scene["target"]["object"])
    np.testing.assert_allclose(g[:2] * 0.1 + np.array([0.46, -0.26]), other["position"][:2], atol=1e-6)
    assert text != scene["instruction"] and counterfactual_targets("push_button", get_task("push_button")
                                                                   .sample_scene(3).to_dict()) is None
    with pytest.raises(ValueError, match="needs grounding_weight > 0"):
        DiffusionConfig.preset("tiny", grounding_counterfactual=True)
    with pytest.raises(ValueError, match="must be true or false"):
        DiffusionConfig.preset("tiny", image_film=True, grounding_weight=1.0, grounding_counterfactual="yes")
    bare = [dict(ep, counterfactual=None) for ep in eps]
    with pytest.raises(ValueError, match="needs episodes with a counterfactual"):
        train_policy(config, window_data_from_arrays(bare, config), data, progress=False, device="cpu")


def test_overhead_crop_cuts_the_native_frame_before_the_resize():
    config = DiffusionConfig.preset("tiny", overhead_crop=(38, 22, 64))
    frames = np.random.default_rng(0).integers(0, 256, (3, 128, 128, 3), dtype=np.uint8)
    want = resize_images(frames[:, 38:102, 22:86], config.image_size)
    assert torch.equal(prepare_images(frames, "overhead", config), want)
    assert not torch.equal(want, resize_images(frames, config.image_size))  # the crop changed the pixels
    assert torch.equal(prepare_images(frames, "wrist", config), resize_images(frames, config.image_size))
    with pytest.raises(ValueError, match="native 128x128"):
        prepare_images(frames[:, :64, :64], "overhead", config)
    # saved and loaded as JSON: a list comes back as the tuple
    assert DiffusionConfig.from_dict(json.loads(json.dumps(config.to_dict()))).overhead_crop == (38, 22, 64)
    for bad, message in (((100, 0, 64), "inside"), ((0, 0), r"overhead_crop must be a list of 3 integers or null, "
                                                          r"got \(0, 0\)"), ((0, 0, True), "list of 3 integers")):
        with pytest.raises(ValueError, match=message):
            DiffusionConfig.preset("tiny", overhead_crop=bad)


def test_the_policy_sees_only_the_overhead_crop():
    """Pixels outside the crop change nothing; inside they do. Training data go through the same crop."""
    torch.manual_seed(0)
    config = DiffusionConfig.preset("tiny", overhead_crop=(32, 32, 64))
    policy = DiffusionPolicy(config, device="cpu")
    ep = synthetic_episodes(1, size=128)[0]
    obs = history_obs(ep, 2)

    def proposals(o):
        return policy.predict_action(o, 3, np.random.default_rng(7))

    outside, inside = dict(obs), dict(obs)
    outside["overhead"] = obs["overhead"].copy()
    outside["overhead"][:, :32] = 255  # rows above the crop
    inside["overhead"] = obs["overhead"].copy()
    inside["overhead"][:, 40:90, 40:90] = 255
    base = proposals(obs)
    np.testing.assert_array_equal(proposals(outside), base)
    assert np.abs(proposals(inside) - base).max() > 1e-4
    data = window_data_from_arrays([ep], config)
    assert data.overhead.shape[1:3] == (config.image_size, config.image_size)
    np.testing.assert_array_equal(data.overhead[:L], prepare_images(ep["overhead"], "overhead", config).numpy())
