"""Parsers that resolve `package://rover_drake_models/...` offline, from this repo's models/ folder."""

from __future__ import annotations

from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant

from rover_drake.paths import models_dir

PACKAGE_NAME = "rover_drake_models"


def add_models_package(package_map: PackageMap) -> PackageMap:
    """Registers `rover_drake_models` (models/package.xml) on `package_map`, if it is not there yet."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))
    return package_map


def make_parser(plant: MultibodyPlant, auto_renaming: bool = False) -> Parser:
    """A Parser for `plant` that knows `package://rover_drake_models/...` (and nothing downloaded)."""
    parser = Parser(plant)
    add_models_package(parser.package_map())
    parser.SetAutoRenaming(auto_renaming)
    return parser


def model_url(relative_path: str) -> str:
    """`package://rover_drake_models/<relative_path>`, e.g. model_url("robot/arm.sdf")."""
    return f"package://{PACKAGE_NAME}/{relative_path.lstrip('/')}"
