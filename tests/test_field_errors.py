"""Every config loader's field errors name the field, the value and the expected form."""

import json

import numpy as np
import pytest

from rover_drake.eval.runner import EvalConfig, check_episodes_per_worker
from rover_drake.fields import expected_form, matches
from rover_drake.policies.diffusion.configuration_diffusion import DiffusionConfig
from rover_drake.rollout.settings import LoopSettings
from rover_drake.tts import TtsConfig
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.prm import PrmConfig


def _raises(build, *words):
    with pytest.raises(ValueError) as info:
        build()
    for word in words:
        assert word in str(info.value), str(info.value)


@pytest.mark.parametrize("kwargs, words", [
    (dict(alpha="wide"), ["TtsConfig.alpha must be a number", "got 'wide'"]),
    (dict(num_proposals="8"), ["TtsConfig.num_proposals must be an integer", "got '8'"]),
    (dict(num_expansions=None), ["TtsConfig.num_expansions must be an integer", "got None"]),
    (dict(clip="yes"), ["TtsConfig.clip must be true or false", "got 'yes'"]),
    (dict(num_proposals=0), ["num_proposals", "0", ">= 1"]),
])
def test_tts_config(kwargs, words):
    _raises(lambda: TtsConfig(**kwargs), *words)


def test_tts_config_takes_numpy_and_integral_numbers():
    assert TtsConfig(num_proposals=np.int64(4), num_expansions=12.0, alpha=np.float64(0.5)).num_candidates == 16


@pytest.mark.parametrize("kwargs, words", [
    (dict(alpha_deg="wide"), ["LoopSettings.alpha_deg must be a number", "got 'wide'"]),
    (dict(N="8"), ["LoopSettings.N must be an integer", "got '8'"]),
    (dict(N=0), ["LoopSettings.N must be an integer >= 1", "got 0"]),
    (dict(M=-1), ["LoopSettings.M must be", "got -1", ">= 0"]),
    (dict(rover="no"), ["LoopSettings.rover must be true or false", "got 'no'"]),
    (dict(task=3), ["LoopSettings.task must be a string", "got 3"]),
    (dict(pose_noise=float("nan")), ["LoopSettings.pose_noise must be", "got nan", "finite number >= 0"]),
    (dict(expansion_sigma=-0.1), ["LoopSettings.expansion_sigma must be", "got -0.1", "null"]),
    (dict(refine_rounds=-1), ["LoopSettings.refine_rounds must be", "got -1", ">= 0"]),
    (dict(chunk_score_steps=0), ["LoopSettings.chunk_score_steps must be", "got 0", ">= 1"]),
    (dict(action_steps="4", policy="dp"), ["LoopSettings.action_steps must be", "got '4'", "an integer or null"]),
    (dict(mode="cone"), ["mode", "'cone'", "('dg', 'random')"]),
    (dict(policy="mlp"), ["policy", "'mlp'", "('dp', 'scripted')"]),
])
def test_loop_settings(kwargs, words):
    _raises(lambda: LoopSettings(**{"policy": "scripted", **kwargs}), *words)


@pytest.mark.parametrize("kwargs, words", [
    (dict(episodes="ten"), ["EvalConfig.episodes must be an integer", "got 'ten'"]),
    (dict(episodes=0), ["EvalConfig.episodes must be", "got 0", ">= 1"]),
    (dict(N=0), ["EvalConfig.N must be", "got 0", ">= 1"]),
    (dict(M=-2), ["EvalConfig.M must be", "got -2", ">= 0"]),
    (dict(K="32"), ["EvalConfig.K must be a list", "got '32'"]),
    (dict(K=(30,)), ["K must be a multiple of 4", "30"]),
    (dict(max_steps=0), ["EvalConfig.max_steps must be", "got 0", "null", "integer >= 1"]),
    (dict(max_steps="long"), ["EvalConfig.max_steps must be", "got 'long'", "an integer or null"]),
    (dict(seed_offset=-1), ["EvalConfig.seed_offset must be", "got -1", ">= 0"]),
    (dict(episodes=60000), ["EvalConfig.seeds / episodes / seed_offset", "60000"]),
    (dict(pose_noise=-1.0), ["EvalConfig.pose_noise must be", "got -1.0", ">= 0"]),
    (dict(alpha_deg=200.0), ["EvalConfig.alpha_deg must be", "got 200.0", "[0, 180]"]),
    (dict(expansion_sigma=-1.0), ["EvalConfig.expansion_sigma must be", "got -1.0", "null"]),
    (dict(methods=("best",)), ["method", "'best'"]),
    (dict(tasks=("fly",)), ["task", "'fly'"]),
])
def test_eval_config(kwargs, words):
    _raises(lambda: EvalConfig(**{"policy": "scripted", **kwargs}), *words)


def test_eval_config_from_its_json_form():
    cfg = EvalConfig(policy="scripted", tasks=("push_button/seen",), K=(32,))
    again = EvalConfig(**json.loads(json.dumps(cfg.__dict__)))  # workers rebuild it from JSON: lists, not tuples
    assert again == cfg


@pytest.mark.parametrize("value", [0, -3, 2.5, "20", True, None])
def test_episodes_per_worker(value):
    _raises(lambda: check_episodes_per_worker(value), "episodes_per_worker", repr(value), "integer >= 1")


@pytest.mark.parametrize("cls, data, words", [
    (PrmConfig, {"dropout": "x"}, ["PrmConfig.dropout must be a number", "got 'x'"]),
    (PrmConfig, {"hidden_size": 64.5}, ["PrmConfig.hidden_size must be an integer", "got 64.5"]),
    (PrmConfig, {"sigma_base": None}, ["PrmConfig.sigma_base must be a number", "got None"]),
    (PrmConfig, {"freeze_text": "no"}, ["PrmConfig.freeze_text must be", "got 'no'", "true or false"]),
    (DiffusionConfig, {"lr": "fast"}, ["DiffusionConfig.lr must be a number", "got 'fast'"]),
    (DiffusionConfig, {"down_dims": 5}, ["DiffusionConfig.down_dims must be", "got 5", "a list of integers"]),
    (DiffusionConfig, {"overhead_crop": [1, 2]}, ["DiffusionConfig.overhead_crop must be", "got [1, 2]", "or null"]),
    (LocatorConfig, {"gain": "x"}, ["LocatorConfig.gain must be a number", "got 'x'"]),
    (LocatorConfig, {"crop": 3}, ["LocatorConfig.crop must be", "got 3", "a list of integers"]),
    (LocatorConfig, {"agree_cos": "high"}, ["LocatorConfig.agree_cos must be", "got 'high'", "a number or null"]),
])
def test_checkpoint_configs(cls, data, words, tmp_path):
    _raises(lambda: cls.from_dict(data), *words)
    path = tmp_path / "config.json"  # the checkpoint loader's path: config.json
    path.write_text(json.dumps(data))
    _raises(lambda: cls.load(path), *words)


def test_presets_check_their_overrides():
    _raises(lambda: PrmConfig.preset("tiny", lr="fast"), "PrmConfig.lr must be a number, got 'fast'")
    _raises(lambda: DiffusionConfig.preset("tiny", horizon="8"), "DiffusionConfig.horizon must be an integer, got '8'")


def test_the_shipped_checkpoint_configs_still_load():
    from rover_drake.paths import checkpoints_dir

    folder = checkpoints_dir()
    loaded = 0
    for name, cls in (("dp", DiffusionConfig), ("prm_small", PrmConfig), ("locator", LocatorConfig)):
        if (folder / name / "config.json").is_file():
            cls.load(folder / name / "config.json")
            loaded += 1
    if not loaded:
        pytest.skip("no shipped checkpoints")


@pytest.mark.parametrize("value, annotation, ok", [
    (3, int, True), (3.0, int, True), (3.5, int, False), (True, int, False), (np.int32(3), int, True),
    (1, float, True), (True, float, False), ("1", float, False),
    (None, "int | None", True), ("a", "float | str", True), ([1, 2], "tuple[int, ...]", True),
    ([1, "x"], "tuple[int, ...]", False), ((1, 2, 3), "tuple[int, int, int]", True),
    ((1, 2), "tuple[int, int, int]", False),
])
def test_matches(value, annotation, ok):
    if isinstance(annotation, str):
        annotation = eval(annotation)
    assert matches(value, annotation) is ok


def test_expected_form():
    assert expected_form(int | None) == "an integer or null"
    assert expected_form(tuple[int, ...]) == "a list of integers"
    assert expected_form(float | str) == "a number or a string"
