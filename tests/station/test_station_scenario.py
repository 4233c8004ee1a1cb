"""Scenario YAML: the default file, files and strings, and clear errors for bad YAML."""

import pytest
from pydrake.systems.sensors import CameraConfig

from rover_drake.station import load_scenario
from rover_drake.station.scenario import DEFAULT_SCENARIO_FILE, Scenario


def test_default_scenario_loads():
    s = load_scenario()
    assert isinstance(s, Scenario)
    assert s.plant_config.time_step > 0
    assert s.plant_config.discrete_contact_approximation in ("lagged", "sap")
    assert s.control_period == pytest.approx(0.1)
    assert set(s.cameras) == {"overhead", "wrist"}
    assert all(isinstance(c, CameraConfig) for c in s.cameras.values())
    assert max(c.width for c in s.cameras.values()) <= 128
    assert s.cameras["wrist"].X_PB.base_frame == "right::gripper"
    names = [d.add_model.name for d in s.scene_directives if d.add_model is not None]
    assert "table" in names and "room" in names
    assert s.directives == []
    assert len(s.initial_right_q) == 6 and len(s.initial_left_q) == 6


def test_scenario_from_file_and_string(tmp_path):
    path = tmp_path / "scenario.yaml"
    path.write_text(DEFAULT_SCENARIO_FILE.read_text().replace("control_period: 0.1", "control_period: 0.2"))
    from_file = load_scenario(filename=path)
    assert from_file.control_period == pytest.approx(0.2)
    # A string overrides only the fields it names; the rest come from the packaged default (maps merge key by key,
    # as Drake's YAML reader does).
    from_string = load_scenario(data="control_period: 0.05\ncameras:\n  overhead:\n    name: overhead\n    width: 64\n"
                                     "    height: 48\n")
    assert from_string.control_period == pytest.approx(0.05)
    assert set(from_string.cameras) == {"overhead", "wrist"}
    assert (from_string.cameras["overhead"].width, from_string.cameras["overhead"].height) == (64, 48)
    assert len(from_string.scene_directives) == len(load_scenario().scene_directives)


def test_bare_scenario_equals_the_packaged_default():
    from pydrake.common.yaml import yaml_dump_typed

    assert yaml_dump_typed(Scenario()) == yaml_dump_typed(load_scenario())


def test_overriding_directives_keeps_the_scene():
    s = load_scenario(data="directives:\n- add_model:\n    name: extra\n"
                           "    file: package://rover_drake_models/scene/table.sdf\n")
    assert [d.add_model.name for d in s.directives] == ["extra"]
    assert "table" in [d.add_model.name for d in s.scene_directives if d.add_model is not None]


@pytest.mark.parametrize("text, words", [
    ("control_period: [0.1", ["malformed"]),
    ("bogus_field: 3", ["unknown", "bogus_field"]),
    ("plant_config:\n  time_stepp: 0.01", ["time_stepp"]),
    ("cameras:\n  wrist:\n    name: wrist\n    widht: 64", ["widht"]),
    # a value of the wrong type: the field (its path), the value and the expected form
    ("control_period: fast", ["control_period must be a number", "got 'fast'"]),
    ("ik_time_step: [1, 2]", ["ik_time_step must be a number", "got [1, 2]"]),
    ("initial_right_gripper_closed: maybe", ["initial_right_gripper_closed must be true or false", "got 'maybe'"]),
    ("initial_right_q: [0.1, 0.5, x, 0.0, 0.7, 1.7]", ["initial_right_q[2] must be a number", "got 'x'"]),
    ("initial_left_q: 5", ["initial_left_q must be a list of numbers", "got '5'"]),
    ("plant_config:\n  time_step: fast", ["plant_config.time_step must be a number", "got 'fast'"]),
    ("cameras:\n  overhead:\n    width: big", ["cameras.overhead.width must be an integer", "got 'big'"]),
    ("directives: 3", ["directives must be a list of ModelDirective", "got '3'"]),
    ("max_lead_angle: .nan", ["max_lead_angle", "nan"]),
    ("control_period: -0.1", ["control_period"]),
    ("plant_config:\n  time_step: 0.0", ["time_step"]),
    ("plant_config:\n  discrete_contact_approximation: tamsi", ["tamsi", "discrete_contact_approximation"]),
    ("initial_right_q: [0.0, 1.0]", ["initial_right_q"]),
    ("cameras:\n  top:\n    name: other", ["cameras.top"]),
    ("- 1\n- 2", ["mapping"]),
    ("finger_open: 0.2", ["finger_open"]),
    ("finger_closed: 0.05", ["finger_closed"]),
])
def test_bad_yaml_names_the_problem(text, words):
    with pytest.raises(ValueError) as info:
        load_scenario(data=text)
    message = str(info.value)
    for word in words:
        assert word in message


def test_missing_file_and_both_sources(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        load_scenario(filename=tmp_path / "nope.yaml")
    with pytest.raises(ValueError, match="not both"):
        load_scenario(filename=DEFAULT_SCENARIO_FILE, data="control_period: 0.1")
