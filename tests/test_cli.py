"""The `rover-drake` command: the top-level help lists every command without importing any of their modules
(no torch), and a named command gets its own flags, the renamed `--verifier` with its old `--prm` spelling."""

import subprocess
import sys

from rover_drake.cli import BENCHES, COMMANDS, build_parser

HELP_IMPORTS = """
import sys
from rover_drake.cli import main
try:
    main([{args}])
except SystemExit:
    pass
print("torch" in sys.modules, "rover_drake.eval.runner" in sys.modules)
"""


def _imports_after(args: str) -> tuple[str, str]:
    done = subprocess.run([sys.executable, "-c", HELP_IMPORTS.format(args=args)], capture_output=True, text=True,
                          check=True)
    return done.stdout.splitlines()[-1], done.stdout


def test_the_top_level_help_lists_the_commands_and_imports_no_torch():
    last, out = _imports_after('"--help"')
    assert last == "False False", out
    for name in [*COMMANDS, "bench"]:
        assert name in out
    last, out = _imports_after('"bench", "--help"')
    assert last == "False False" and all(name in out for name in BENCHES), out


def test_a_named_command_gets_its_flags_and_the_old_prm_spelling():
    last, out = _imports_after('"eval", "--help"')
    assert "--verifier VERIFIER, --prm VERIFIER" in out and last.endswith("True"), out
    for flag in ("--verifier", "--prm"):
        args = build_parser(["eval", flag, "x", "--out", "o"]).parse_args(["eval", flag, "x", "--out", "o"])
        assert args.verifier == "x" and not hasattr(args, "prm")
    for argv in (["prm-ranking", "--data", "d", "--out", "o"], ["fit-consensus-prior", "--data", "d", "--out", "o"]):
        assert build_parser(argv).parse_args([*argv, "--prm", "f"]).verifier == "f"
    assert build_parser(["bench", "loop"]).parse_args(["bench", "loop"]).verifier == "prm"
    collect = ["collect", "--task", "pick_place", "--episodes", "1", "--out", "o"]
    for flag in ("--verifier", "--prm-checkpoint"):  # a checkpoint folder: its weights' hash goes in the header
        assert build_parser(collect).parse_args([*collect, flag, "f"]).prm_checkpoint == "f"
