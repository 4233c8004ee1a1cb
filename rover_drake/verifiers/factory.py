"""One spec to one verifier: the only place in the library that branches on a verifier's kind.

    verifier, note = load_verifier(None, task="pick_place")          # the default: the shipped locator verifier
    verifier, note = load_verifier("models/checkpoints/prm_small")   # a PRM checkpoint folder
    verifier, note = load_verifier("consensus", num_proposals=8)

A spec is a checkpoint folder (a PRM's or a locator verifier's; `checkpoint_kind` reads which from its
config.json), one of the words `WORDS`, or None for the default verifier (`DEFAULT_LOCATOR`, else the shipped PRM,
else an untrained PRM; the note says which). A word wins over a folder of the same name: write `./prm` for a
folder called prm.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rover_drake.checkpoints import CONFIG_NAME, WEIGHTS_NAME

WORDS = ("consensus", "oracle", "prm")  # prm: the shipped PRM (else an untrained one), the default before locators
KINDS = ("prm", "locator", "consensus", "oracle")
DEFAULT_LOCATOR = "locator"  # models/checkpoints/locator: the shipped locator verifier, the default verifier
FORMS = (f"a checkpoint folder (a PRM's or a locator verifier's, with {CONFIG_NAME} and {WEIGHTS_NAME}), "
         "'consensus', 'oracle', 'prm' (the shipped PRM) or None (the default verifier)")


def checkpoint_kind(folder: str | Path) -> str:
    """What a verifier checkpoint folder holds, from its config.json: "locator" (`LocatorConfig`, kind "locator")
    or "prm" (a `PrmConfig`, which has no kind field)."""
    path = Path(folder) / CONFIG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"verifier checkpoint {folder} has no {CONFIG_NAME} (expected a checkpoint folder "
                                f"with {CONFIG_NAME} and {WEIGHTS_NAME})")
    try:
        cfg = json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from exc
    kind = cfg.get("kind", "prm") if isinstance(cfg, dict) else None
    if kind not in ("prm", "locator"):
        raise ValueError(f"{path}: unknown verifier kind {kind!r}; expected a PRM config or kind 'locator'")
    return kind


def shipped_locator() -> Path | None:
    """models/checkpoints/locator when it holds a checkpoint, else None."""
    from rover_drake.paths import checkpoints_dir

    try:
        folder = checkpoints_dir() / DEFAULT_LOCATOR
    except FileNotFoundError:
        return None
    return folder if (folder / CONFIG_NAME).is_file() and (folder / WEIGHTS_NAME).is_file() else None


def resolve_spec(spec: str | Path | None) -> tuple[str, Path | None]:
    """(the kind a spec names, its checkpoint folder or None), from config.json alone (no weights are loaded).

    The folder is None for the words "consensus" and "oracle" and for an untrained PRM (no shipped one)."""
    from rover_drake.verifiers.prm.checkpoint import find_prm_checkpoint

    if spec is None:
        locator = shipped_locator()
        return ("locator", locator) if locator is not None else ("prm", find_prm_checkpoint())
    if not isinstance(spec, (str, Path)) or str(spec) == "":
        raise ValueError(f"verifier {spec!r}: expected {FORMS}")
    if isinstance(spec, str) and spec in WORDS:
        return (spec, None) if spec != "prm" else ("prm", find_prm_checkpoint())
    folder = Path(spec)
    if not folder.is_dir():
        raise FileNotFoundError(f"verifier {str(spec)!r} is neither a checkpoint folder nor a known word; expected "
                                f"{FORMS}")
    return checkpoint_kind(folder), folder


def describe_spec(spec: str | Path | None) -> tuple[Path | None, str]:
    """(the checkpoint folder of a spec or None, a short note naming what it resolves to), without loading."""
    kind, folder = resolve_spec(spec)
    if folder is not None:
        return folder, str(folder)
    return None, kind if kind != "prm" else "an untrained PRM (no checkpoint)"


def bound_to(spec: str | Path | None, consensus_prior: float | str = 0.0) -> frozenset[str]:
    """Which of `load_verifier`'s `task` and `num_proposals` the verifier of `spec` depends on: "task" for a
    locator verifier, the oracle or a prior file's per-task weights; "num_proposals" for consensus. A caller
    running several tasks or budgets loads one verifier per value of these and shares it otherwise."""
    kind = resolve_spec(spec)[0]
    out = set()
    if kind in ("locator", "oracle") or isinstance(consensus_prior, (str, Path)):
        out.add("task")
    if kind == "consensus":
        out.add("num_proposals")
    return frozenset(out)


def load_verifier(spec: str | Path | None = None, *, task: str | None = None, dtype: str = "auto",
                  device: str | None = None, score_form: str | None = None, consensus_prior: float | str = 0.0,
                  num_proposals: int | None = None, kinds: tuple[str, ...] = KINDS) -> tuple[Any, str]:
    """The verifier a spec names (see the module doc), and a sentence saying which.

    task: binds a locator verifier (its head is conditioned on the task) and the oracle (the task's scripted
        expert), and picks a prior file's weights; required for those.
    dtype: the scoring dtype ("auto", "fp32", "bf16"; rover_drake/precision.py); the locator and the reference
        scorers score in fp32/fp64 only.
    score_form, consensus_prior: what a PRM ranks by (`RoVerPrm.set_score_form`) and its consensus prior (a weight
        or a prior file, `consensus_prior.ConsensusPrior`); PRMs only.
    num_proposals: the consensus scorer's N (the first N scored rows are the proposals); required for it.
    kinds: the kinds (`KINDS`) the caller takes; a spec of another kind is refused naming it (a consensus prior is
        fitted for PRMs only, say).
    """
    from rover_drake.precision import check_dtype_name
    from rover_drake.verifiers.consensus_prior import check_prior_spec, prior_is_on

    check_dtype_name(dtype)
    consensus_prior = check_prior_spec(consensus_prior)
    kind, folder = resolve_spec(spec)
    if kind not in kinds:
        raise ValueError(f"verifier {str(spec) if spec is not None else 'default'!r} is a {kind} verifier; this takes "
                         f"{' or '.join(kinds)} verifiers")
    if kind != "prm" and (score_form is not None or prior_is_on(consensus_prior)):
        what = "a locator verifier has its own rule (config.json: gain, agree_cos)" if kind == "locator" \
            else f"the {kind} scorer has no PRM reward"
        raise ValueError(f"{what}; score_form and consensus_prior are for PRM checkpoints (verifier "
                         f"{str(spec) if spec is not None else 'the default'!r})")
    if kind in ("locator", "oracle") and not task:
        raise ValueError(f"the {kind} verifier ({spec if spec is not None else 'the default'}) is bound to one task: "
                         "pass task=")
    if kind in ("consensus", "oracle") and dtype == "bf16":
        raise ValueError(f"the {kind} scorer computes in float64; dtype must be 'auto' or 'fp32', got {dtype!r}")
    default = "the default verifier: " if spec is None else ""
    if kind == "oracle":
        from rover_drake.verifiers.reference import OracleScorer

        return OracleScorer(task), "oracle: nearest candidate to the scripted expert"
    if kind == "consensus":
        from rover_drake.verifiers.reference import ConsensusScorer

        if num_proposals is None:
            raise ValueError("the consensus scorer needs num_proposals (the N proposals it averages)")
        return ConsensusScorer(num_proposals), "consensus: nearest candidate to the proposals' mean"
    if kind == "locator":
        from rover_drake.verifiers.locator.modeling_locator import LocatorVerifier

        scorer = LocatorVerifier.from_pretrained(folder, device=device).for_task(task)
        scorer.set_dtype(dtype)
        return scorer, f"{default}locator verifier {folder} ({task})"
    from rover_drake.verifiers.prm.checkpoint import default_prm
    from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

    if spec not in (None, "prm"):  # a PRM checkpoint folder
        prm, what = RoVerPrm.from_pretrained(folder, device=device), f"PRM checkpoint {folder}"
    else:
        prm, what = default_prm(device=device)
        if spec is None:
            what = f"{default}no locator verifier at models/checkpoints/{DEFAULT_LOCATOR}; {what}"
    prm.set_dtype(dtype)
    prm.set_score_form(score_form)
    if prior_is_on(consensus_prior):
        from rover_drake.verifiers.consensus_prior import ConsensusPrior, resolve_prior

        if isinstance(consensus_prior, str) and not task:
            raise ValueError(f"the consensus prior file {consensus_prior} holds weights per task: pass task=")
        prm = ConsensusPrior(prm, resolve_prior(consensus_prior, task))
        what += (f", under the consensus prior of {consensus_prior} ({task})" if isinstance(consensus_prior, str)
                 else f", under a consensus prior of weight {consensus_prior:g}")
    return prm, what
