"""The station's scenario: a dataclass loaded from YAML with Drake's typed YAML tools.

In the style of RussTedrake/manipulation's `scenarios.py`: the plant config, the scene as model directives, the
cameras as Drake `CameraConfig`s, and the robot's initial pose and controller settings. Unknown fields and
malformed YAML raise ValueError naming the problem.
"""

import copy
import dataclasses
import functools
import math
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig

DEFAULT_SCENARIO_FILE = Path(__file__).with_name("default_scenario.yaml")

# Discrete contact approximations under which Drake honours PD-controlled actuators (TAMSI silently ignores them).
SUPPORTED_CONTACT_APPROXIMATIONS = ("lagged", "sap", "similar")

ARMS = ("left", "right")
ARM_DOF = 6
FINGER_TRAVEL = 0.05  # the finger joints' upper limit (models/robot/arm.sdf), m


def _default_plant_config() -> MultibodyPlantConfig:
    return MultibodyPlantConfig(time_step=0.005, discrete_contact_approximation="lagged")


@dataclasses.dataclass
class _PackagedObjects:
    """The structured defaults, read from default_scenario.yaml so that file stays their one source."""

    scene_directives: typing.List[ModelDirective] = dataclasses.field(default_factory=list)
    cameras: typing.Dict[str, CameraConfig] = dataclasses.field(default_factory=dict)


@functools.lru_cache(maxsize=1)
def _packaged_objects() -> _PackagedObjects:
    return yaml_load_typed(schema=_PackagedObjects, filename=str(DEFAULT_SCENARIO_FILE),
                           allow_yaml_with_no_schema=True)


def _default_scene_directives() -> typing.List[ModelDirective]:
    return copy.deepcopy(_packaged_objects().scene_directives)


def _default_cameras() -> typing.Dict[str, CameraConfig]:
    return copy.deepcopy(_packaged_objects().cameras)


@dataclasses.dataclass
class Scenario:
    """Everything `build_station` needs. A bare `Scenario()` equals `load_scenario()` (default_scenario.yaml).

    (No `from __future__ import annotations` in this module: Drake's YAML reader needs real annotation types.)"""

    # The plant: a discrete time step and a SAP-family contact approximation.
    plant_config: MultibodyPlantConfig = dataclasses.field(default_factory=_default_plant_config)
    # Seconds between control ticks; one action applies per tick.
    control_period: float = 0.1
    # The differential-IK integrator's Euler step (seconds).
    ik_time_step: float = 0.01
    # The fixed scene (room, table) as Drake model directives; the robot itself is always added.
    scene_directives: typing.List[ModelDirective] = dataclasses.field(default_factory=_default_scene_directives)
    # Extra models, e.g. a task's objects (free bodies with default poses, or welded). A YAML list replaces the
    # default one whole, so they live apart from the scene: overriding them keeps the table.
    directives: typing.List[ModelDirective] = dataclasses.field(default_factory=list)
    # Cameras by name; each exports `{name}.rgb_image`. X_PB.base_frame is "world" or a scoped frame name such as
    # "right::gripper". In YAML, a camera's fields merge into the default camera of that name.
    cameras: typing.Dict[str, CameraConfig] = dataclasses.field(default_factory=_default_cameras)
    # Initial joint positions (rad) of the arms, j1..j6.
    # (Right: the gripper points down 20 cm over the table at (0.45, -0.2); left: parked up and aside.)
    initial_right_q: typing.List[float] = dataclasses.field(
        default_factory=lambda: [0.11, 0.5489, 1.8948, 0.0013, 0.6981, 1.6793])
    initial_left_q: typing.List[float] = dataclasses.field(
        default_factory=lambda: [0.5961, 0.04, 2.2481, 0.0011, 0.8536, 2.1657])
    # Whether each gripper starts closed.
    initial_right_gripper_closed: bool = False
    initial_left_gripper_closed: bool = False
    # Finger targets (m, per finger, from the gripper's centre plane to the pad): open and closed.
    finger_open: float = 0.045
    finger_closed: float = 0.0
    # How far the end-effector target may lead the measured pose before it is re-anchored (m, rad).
    max_lead_distance: float = 0.03
    max_lead_angle: float = 0.3
    # Gravity compensation of the arms, as a cobot's own controller does it (the plant disables their gravity).
    arm_gravity_compensation: bool = True


class _TagTolerantLoader(yaml.SafeLoader):
    """Reads Drake's `!Tag` variant markers as plain nodes: used only to name unknown top-level fields."""


def _construct_tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_TagTolerantLoader.add_multi_constructor("!", _construct_tagged)


def _check(scenario: Scenario) -> Scenario:
    """Raises ValueError naming the field when a loaded scenario cannot build a station."""
    cfg = scenario.plant_config
    if not cfg.time_step > 0:
        raise ValueError(f"plant_config.time_step must be > 0 (a discrete plant); got {cfg.time_step}")
    if cfg.discrete_contact_approximation == "":
        cfg.discrete_contact_approximation = "lagged"
    if cfg.discrete_contact_approximation not in SUPPORTED_CONTACT_APPROXIMATIONS:
        raise ValueError(
            f"plant_config.discrete_contact_approximation is {cfg.discrete_contact_approximation!r}; expected one "
            f"of {SUPPORTED_CONTACT_APPROXIMATIONS} (TAMSI ignores the arms' PD actuators)")
    for name in ("control_period", "ik_time_step", "max_lead_distance", "max_lead_angle"):
        value = getattr(scenario, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0; got {value!r}")
    if scenario.ik_time_step > scenario.control_period:
        raise ValueError(f"ik_time_step ({scenario.ik_time_step}) must not exceed control_period "
                         f"({scenario.control_period})")
    for side in ARMS:
        q = getattr(scenario, f"initial_{side}_q")
        if len(q) != ARM_DOF or not all(math.isfinite(float(v)) for v in q):
            raise ValueError(f"initial_{side}_q must be {ARM_DOF} finite joint angles (rad); got {q!r}")
    if not (0.0 <= scenario.finger_closed < scenario.finger_open <= FINGER_TRAVEL):
        raise ValueError(f"finger targets must satisfy 0 <= finger_closed < finger_open <= {FINGER_TRAVEL} m "
                         f"(per finger); got finger_closed={scenario.finger_closed}, "
                         f"finger_open={scenario.finger_open}")
    for key, cam in scenario.cameras.items():
        if cam.name != key:
            raise ValueError(f"cameras.{key}.name is {cam.name!r}; it must equal its key {key!r}")
        if not (0 < cam.width <= 4096 and 0 < cam.height <= 4096):
            raise ValueError(f"cameras.{key}: width and height must be in 1..4096; got {cam.width}x{cam.height}")
    return scenario


def load_scenario(filename: typing.Union[str, Path, None] = None, data: typing.Optional[str] = None,
                  defaults: typing.Optional["Scenario"] = None) -> Scenario:
    """Loads a Scenario from a YAML file or string; with neither, the packaged `default_scenario.yaml`.

    Fields missing from the YAML keep the values of `defaults` (`Scenario()`, the packaged default, when None). Maps
    such as `cameras` merge key by key; lists such as `directives` are replaced whole. Raises ValueError naming the
    bad field, or the YAML syntax error.
    """
    if filename is not None and data is not None:
        raise ValueError("load_scenario takes a filename or a data string, not both")
    if filename is None and data is None:
        filename = DEFAULT_SCENARIO_FILE
    base = defaults if defaults is not None else Scenario()
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise FileNotFoundError(f"scenario file not found: {path}")
        text = path.read_text()
        where = str(path)
    else:
        text = data
        where = "<scenario string>"
    try:
        parsed = yaml.load(text, Loader=_TagTolerantLoader)
    except yaml.YAMLError as exc:
        raise ValueError(f"malformed scenario YAML in {where}: {exc}") from exc
    if parsed is not None and not isinstance(parsed, dict):
        raise ValueError(f"scenario YAML in {where} must be a mapping of Scenario fields; got {type(parsed).__name__}")
    if isinstance(parsed, dict):
        known = {f.name for f in dataclasses.fields(Scenario)}
        unknown = sorted(set(parsed) - known)
        if unknown:
            raise ValueError(f"unknown scenario field(s) {unknown} in {where}; known fields: {sorted(known)}")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=base)
    except yaml.YAMLError as exc:
        raise ValueError(f"malformed scenario YAML in {where}: {exc}") from exc
    except (RuntimeError, TypeError, KeyError, AttributeError, ValueError) as exc:
        raise ValueError(f"invalid scenario YAML in {where}: {_name_the_field(text, base) or ''}{exc}") from exc
    return _check(scenario)


_LOAD_ERRORS = (RuntimeError, TypeError, KeyError, AttributeError, ValueError, yaml.YAMLError)


def _field_types(schema) -> dict:
    """{field name: annotation} of a dataclass or of a pydrake config (its `__fields__`)."""
    if dataclasses.is_dataclass(schema):
        return typing.get_type_hints(schema)
    return {f.name: f.type for f in getattr(schema, "__fields__", ())}


def _expected_form(annotation, plural: bool = False) -> str:
    """A reader's description of what a field of this annotation takes."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    names = {float: ("a number", "numbers"), int: ("an integer", "integers"), bool: ("true or false", "booleans"),
             str: ("a string", "strings")}
    if annotation in names:
        return names[annotation][plural]
    if origin in (list, typing.List):
        return f"a list of {_expected_form(args[0], plural=True) if args else 'items'}"
    if origin in (dict, typing.Dict):
        return f"a mapping of names to {_expected_form(args[1], plural=True) if len(args) == 2 else 'values'}"
    if origin is typing.Union:
        forms = [_expected_form(a, plural) for a in args if a is not type(None)]
        return " or ".join(forms) + (" (or null)" if type(None) in args else "")
    name = getattr(annotation, "__name__", str(annotation))
    return f"{name} mappings" if plural else f"{'an' if name[:1] in 'AEIOU' else 'a'} {name} mapping"


def _inner(annotation, key: typing.Optional[str]):
    """The annotation of a child: a field of a schema (`key`), an item of a list or a value of a dict (None)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Union and len([a for a in args if a is not type(None)]) == 1:
        return _inner(next(a for a in args if a is not type(None)), key)
    if origin in (list, typing.List):
        return args[0] if args else None
    if origin in (dict, typing.Dict):
        return args[1] if len(args) == 2 else None
    return _field_types(annotation).get(key) if annotation is not None and key is not None else None


def _shown(node) -> str:
    if isinstance(node, yaml.ScalarNode):
        return repr(node.value)
    text = " ".join(yaml.serialize(node).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _name_the_field(text: str, base: Scenario) -> typing.Optional[str]:
    """"<field path> must be <form>, got <value>: " for the one field without which Drake's typed load succeeds
    (Drake's errors name the value, not the field), descending into maps and lists; None when no single field is
    to blame (several bad fields) or the YAML cannot be composed."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError:
        return None

    def loads() -> bool:
        try:
            yaml_load_typed(schema=Scenario, data=yaml.serialize(root), defaults=copy.deepcopy(base))
        except _LOAD_ERRORS:
            return False
        return True

    path, node, annotation, blamed = "", root, Scenario, None
    while isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
        culprit = None
        for i in range(len(node.value)):
            child = node.value.pop(i)
            try:
                passes = loads()
            finally:
                node.value.insert(i, child)
            if passes:
                culprit = i
                break
        if culprit is None:
            break
        if isinstance(node, yaml.MappingNode):
            key, child = node.value[culprit]
            name = key.value
            dict_like = typing.get_origin(annotation) in (dict, typing.Dict)
            annotation = _inner(annotation, None if dict_like else name)
            path += f".{name}" if path else name
        else:
            child = node.value[culprit]
            annotation = _inner(annotation, None)
            path += f"[{culprit}]"
        node, blamed = child, child
    if blamed is None:
        return None
    if annotation is None:
        return f"{path} is {_shown(blamed)}: "
    return f"{path} must be {_expected_form(annotation)}, got {_shown(blamed)}: "
