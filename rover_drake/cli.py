"""The `rover-drake` command. Thin: each subcommand parses its flags, then calls the library.

Each subcommand lives in a library module that defines `add_arguments(parser)` and `run(args) -> int`;
only the named subcommand's module is imported, so that `rover-drake --help` stays fast (no torch) and one broken
extra cannot break the rest.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS = {
    "collect": ("rover_drake.rollout.collect", "record scripted-expert demonstrations"),
    "train-prm": ("rover_drake.verifiers.prm.train", "train the RoVer process reward model"),
    "train-locator": ("rover_drake.verifiers.locator.train_locator", "train the locator verifier on episodes with object poses"),
    "train-verifier": ("rover_drake.verifiers.train_verifier",
                       "train a locator, then a PRM that sees through it (train-locator, then train-prm)"),
    "train-policy": ("rover_drake.rollout.train_policy", "train the Diffusion Policy base on demonstrations"),
    "diagram": ("rover_drake.systems.diagram_files", "write the closed loop's diagram (.dot, .svg)"),
    "eval": ("rover_drake.eval.runner", "evaluate a policy with and without RoVer"),
    "analyze-actions": ("rover_drake.eval.action_analysis", "the policy-expert action gap (paper Appendix A.2)"),
    "prm-ranking": ("rover_drake.eval.ranking_share", "the PRM's share of the oracle's gain on policy-like candidates"),
    "fit-consensus-prior": ("rover_drake.eval.fit_prior",
                            "fit the PRM's consensus prior per task and pose dimension on training demonstrations"),
    "prm-proposals": ("rover_drake.eval.policy_proposals",
                      "record a base policy's proposals on demonstrations, for the PRM's policy-proposal tuples"),
    "soak": ("rover_drake.rollout.soak", "RoVer episodes back to back: resident-memory growth per episode"),
}
BENCHES = {
    "sim": ("rover_drake.bench.sim", "station speed: wall s per sim s, render ms"),
    "prm": ("rover_drake.bench.prm", "PRM scoring speed with and without the perception cache"),
    "loop": ("rover_drake.bench.loop", "closed-loop tick breakdown and real-time factor"),
    "dp": ("rover_drake.bench.dp", "one Diffusion Policy call: the time-major U-Net against PyTorch's layers"),
}


def _add(sub, name, module, help_text, load: bool):
    """One subcommand; `load` imports its module for its flags (skipped when another subcommand is named, so that
    `rover-drake --help` and each command import only what they need)."""
    p = sub.add_parser(name, help=help_text, description=help_text)
    p.set_defaults(_module=module)
    if load:
        try:
            importlib.import_module(module).add_arguments(p)
        except ImportError as exc:  # keep the rest of the CLI usable
            p.set_defaults(_import_error=exc)
    return p


def _named(argv) -> tuple[str, ...] | None:
    """The subcommand path argv names: ("eval",), ("bench", "loop"), ("bench",), () for none; None for argv None
    (every subcommand's flags are added). The top-level parser's only option is -h, so the first word that is not
    an option is the command."""
    if argv is None:
        return None
    words = [a for a in argv if not a.startswith("-")]
    if not words:
        return ()
    return tuple(words[:2]) if words[0] == "bench" else (words[0],)


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The command's parser. With `argv`, only the subcommand it names imports its module for its flags (the
    top-level help lists the commands from `COMMANDS` and `BENCHES` alone); without, every subcommand's are added."""
    named = _named(argv)
    parser = argparse.ArgumentParser(prog="rover-drake", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in COMMANDS.items():
        _add(sub, name, module, help_text, load=named is None or named == (name,))
    bench = sub.add_parser("bench", help="benchmarks; each compares two things in one run")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    for name, (module, help_text) in BENCHES.items():
        _add(bench_sub, name, module, help_text, load=named is None or named == ("bench", name))
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    if getattr(args, "_import_error", None) is not None:
        print(f"rover-drake: {args._module} is not available: {args._import_error}", file=sys.stderr)
        return 2
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        # Library errors already name the problem and the expected form.
        print(f"rover-drake: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
