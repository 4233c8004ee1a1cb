"""`rover-drake diagram`: write the closed loop's Drake diagram as Graphviz .dot (always) and .svg (with `dot`)."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


def build_default_loop(task: str = "pick_place", seed: int = 0):
    """The default RoVer loop for `task`, with a tiny untrained PRM (the structure does not depend on weights)."""
    from rover_drake.verifiers.prm.configuration_prm import PrmConfig
    from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task

    t = get_task(task)
    return build_loop(t, t.sample_scene(seed, "seen"), prm=RoVerPrm(PrmConfig.preset("tiny")))


def write_diagram(out_dir: str | Path, task: str = "pick_place", name: str = "rover_loop") -> list[Path]:
    """Writes `{name}.dot` (the loop, station collapsed) and `{name}_full.dot` (one level into the station), plus
    an .svg of each when Graphviz's `dot` is on PATH. Returns the paths written."""
    import pydot

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    diagram = build_default_loop(task).diagram
    written = []
    for suffix, depth in (("", 1), ("_full", 2)):
        src = diagram.GetGraphvizString(max_depth=depth)
        dot_path = out / f"{name}{suffix}.dot"
        dot_path.write_text(src)
        written.append(dot_path)
        if shutil.which("dot"):
            graphs = pydot.graph_from_dot_data(src)
            if not graphs:
                raise ValueError(f"pydot could not parse the Graphviz source written to {dot_path}")
            svg_path = out / f"{name}{suffix}.svg"
            graphs[0].write_svg(str(svg_path))
            written.append(svg_path)
    return written


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("diagrams"), help="output folder (default diagrams/)")
    parser.add_argument("--task", default="pick_place", help="the task whose scene the loop is built for")


def run(args: argparse.Namespace) -> int:
    paths = write_diagram(args.out, task=args.task)
    for p in paths:
        print(p)
    if not any(p.suffix == ".svg" for p in paths):
        print("Graphviz `dot` not found: wrote .dot only (apt-get install graphviz for .svg)")
    return 0
