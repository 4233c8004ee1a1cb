"""The closed loop on the real station: structure, the per-tick cache with a real PRM, and the observation."""

import numpy as np
import pytest

from rover_drake.policies import ScriptedNoisyPolicy
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.rollout import run_episode
from rover_drake.systems.loop import build_loop
from rover_drake.tasks import get_task
from rover_drake.tts import TtsConfig


class CountingPrm:
    """A real (tiny, untrained) RoVerPrm that counts its pre_encode and score calls."""

    def __init__(self):
        import torch

        torch.manual_seed(0)
        self.prm = RoVerPrm(PrmConfig.preset("tiny", image_size=128, patch_size=16))
        self.pre_encode_calls = 0
        self.score_sizes = []

    def pre_encode(self, obs):
        self.pre_encode_calls += 1
        return self.prm.pre_encode(obs)

    def score(self, cache, actions):
        self.score_sizes.append(len(actions))
        return self.prm.score(cache, actions)


@pytest.fixture(scope="module")
def run():
    task = get_task("pick_place")
    scene = task.sample_scene(0, "seen")
    prm = CountingPrm()
    loop = build_loop(task, scene, policy=ScriptedNoisyPolicy(task, pose_noise=0.3), prm=prm,
                      config=TtsConfig(num_proposals=4, num_expansions=8))
    summary = run_episode(loop, seed=1, max_steps=5, stop_on_success=False)
    return loop, prm, summary


def test_loop_has_the_expected_subsystems_and_connections(run):
    loop, _, _ = run
    names = {s.get_name() for s in loop.diagram.GetSystems()}
    assert {"station", "observation", "policy", "prm", "rover_selector", "privileged"} <= names
    conn = {(dst.get_name(), dst.get_input_port(i).get_name()): (src.get_name(), src.get_output_port(j).get_name())
            for (dst, i), (src, j) in loop.diagram.connection_map().items()}
    assert conn[("station", "right.action")] == ("rover_selector", "action")
    assert conn[("rover_selector", "proposals")] == ("policy", "proposals")
    assert conn[("rover_selector", "prm")] == ("prm", "prm")
    for sink in ("policy", "prm"):  # one observation, built once, for both
        assert conn[(sink, "observation")] == ("observation", "observation")
    assert conn[("observation", "overhead")] == ("station", "overhead.rgb_image")
    assert conn[("observation", "wrist")] == ("station", "wrist.rgb_image")
    assert conn[("observation", "privileged")] == ("privileged", "privileged")


def test_real_prm_encodes_once_per_tick_and_scores_in_one_batch(run):
    loop, prm, summary = run
    assert summary.steps == 5
    assert prm.pre_encode_calls == 5
    assert prm.score_sizes == [4, 12] * 5
    assert set(summary.tick_ms) == {"render", "policy", "pre_encode", "expand", "score", "total"}
    assert summary.tick_ms["pre_encode"] > 0 and summary.tick_ms["score"] > 0


def test_the_observation_is_the_stations_cameras_and_state():
    """What the policy and the PRM see is the station's images and arm state, the scene's instruction, the time;
    the scripted expert's first action comes from that observation."""
    from rover_drake.systems.observation_system import image_to_rgb

    task = get_task("pick_place")
    scene = task.sample_scene(3, "seen")
    loop = build_loop(task, scene, policy=ScriptedNoisyPolicy(task, pose_noise=0.0), rover=False)
    context = loop.create_context(seed=0)
    obs = loop.diagram.GetOutputPort("observation").Eval(context)
    station_context = loop.station.GetMyContextFromRoot(context)
    for cam in ("overhead", "wrist"):
        direct = image_to_rgb(loop.station.GetOutputPort(f"{cam}.rgb_image").Eval(station_context))
        assert obs[cam].shape == (128, 128, 3) and np.array_equal(obs[cam], direct)
    assert np.allclose(obs["state"][:6], loop.station.GetOutputPort("right.state").Eval(station_context)[:6])
    np.testing.assert_array_equal(obs["state"][6:], [1.0, 0.0])  # open: no command has run yet
    assert obs["instruction"] == scene.instruction and obs["time"] == 0.0
    action = loop.diagram.GetOutputPort("action").Eval(context)
    assert np.allclose(action, task.expert_action(scene, obs))


def test_rover_needs_a_prm():
    task = get_task("pick_place")
    with pytest.raises(ValueError, match="needs a prm"):
        build_loop(task, task.sample_scene(0, "seen"))


def test_write_diagram(tmp_path):
    import shutil

    from rover_drake.systems.diagram_files import write_diagram

    paths = write_diagram(tmp_path)
    dot = (tmp_path / "rover_loop.dot").read_text()
    assert "rover_selector" in dot and "policy" in dot and "prm" in dot
    if shutil.which("dot"):
        assert (tmp_path / "rover_loop.svg").read_text().lstrip().startswith(("<?xml", "<svg"))
    assert len(paths) in (2, 4)


def test_default_prm_uses_a_shipped_checkpoint_when_there_is_one(tmp_path, monkeypatch):
    from rover_drake.paths import models_dir
    from rover_drake.verifiers.prm.checkpoint import default_prm, find_prm_checkpoint

    (tmp_path / "package.xml").write_text((models_dir() / "package.xml").read_text())
    monkeypatch.setenv("ROVER_DRAKE_MODELS", str(tmp_path))
    assert find_prm_checkpoint() is None
    assert "UNTRAINED" in default_prm(preset="tiny")[1]
    RoVerPrm(PrmConfig.preset("tiny")).save_pretrained(tmp_path / "checkpoints" / "my_prm")
    (tmp_path / "checkpoints" / "not_a_prm").mkdir()
    (tmp_path / "checkpoints" / "not_a_prm" / "config.json").write_text('{"kind": "policy"}')
    (tmp_path / "checkpoints" / "not_a_prm" / "model.safetensors").write_bytes(b"")
    assert find_prm_checkpoint() == tmp_path / "checkpoints" / "my_prm"
    prm, what = default_prm()
    assert "trained PRM checkpoint" in what and prm.config.preset_name == "tiny"


def test_arm_observation_matches_the_station_state(run):
    """ArmObservation (used when a station's right.state has action feedthrough) reports the same 8-D state."""
    from rover_drake.station.arm_controller import TCP_FRAME
    from rover_drake.systems import ArmObservation

    loop, _, _ = run
    context = loop.create_context(seed=0)
    station_context = loop.station.GetMyContextFromRoot(context)
    tcp = loop.plant.GetFrameByName(TCP_FRAME, loop.plant.GetModelInstanceByName("right"))
    obs = ArmObservation(tcp.body().index(), tcp.GetFixedPoseInBodyFrame())
    obs_context = obs.CreateDefaultContext()
    obs.GetInputPort("body_poses").FixValue(obs_context, loop.station.GetOutputPort("body_poses").Eval(station_context))
    state = loop.station.GetOutputPort("right.state").Eval(station_context)
    obs.GetInputPort("gripper_onehot").FixValue(obs_context, state[6:8])
    assert np.allclose(obs.GetOutputPort("state").Eval(obs_context), state, atol=1e-12)
