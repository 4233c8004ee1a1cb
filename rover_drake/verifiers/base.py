"""The verifier protocol (docs/interfaces.md) and a validator: what RoVer needs from anything that ranks candidates.

The paper's PRM (`prm.modeling_prm.RoVerPrm`), the locator verifier for one task
(`locator.modeling_locator.LocatorScorer`, from `LocatorVerifier.for_task`), the reference scorers
(`reference.OracleScorer`, `reference.ConsensusScorer`) and a PRM under a consensus prior
(`consensus_prior.ConsensusPrior`) all follow it; `factory.load_verifier` builds any of them from one spec.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

REQUIRED = ("pre_encode", "score")
SIGNATURES = "pre_encode(obs) -> cache, score(cache, actions[K, 7]) -> (rewards[K], directions[K, 6])"


@runtime_checkable
class Verifier(Protocol):
    """What RoVer needs from a verifier.

    `pre_encode(obs)` runs once per control tick on the observation dict (docs/interfaces.md) and returns an
    opaque cache: whatever the verifier wants to keep of this tick's observation (a PRM's perception prefix, the
    expert action, nothing).

    `score(cache, actions)` ranks candidates against that cache: actions `[K, 7]` are world-frame actions in
    normalized action units (pose in [-1, 1], gripper last); it returns rewards `[K]` (higher is better) and
    directions `[K, 6]`, unit pose directions toward improvement, or zeros where the verifier has none (the
    reference scorers; only direction-guided expansion reads them). Torch tensors or numpy arrays are accepted
    and returned; the selector converts.

    Optional: `condition(cache, proposals[N, 7]) -> cache` for a verifier that reads the tick's base-policy
    proposals (a PRM with proposal context, the locator's steering, the consensus prior). `rover_select` calls it
    once per tick, before the first `score`, with the finite proposals as they are scored; a verifier without it
    scores the unconditioned cache. It is not part of the runtime check, since a verifier may omit it.
    """

    def pre_encode(self, obs: dict[str, Any]) -> Any: ...

    def score(self, cache: Any, actions: Any) -> tuple[Any, Any]: ...


def check_verifier(verifier: Any) -> None:
    """Raise ValueError naming the missing method when `verifier` does not follow the protocol."""
    for name in REQUIRED:
        if not callable(getattr(verifier, name, None)):
            raise ValueError(f"{type(verifier).__name__} is not a verifier: it needs {name}() ({SIGNATURES})")
    condition = getattr(verifier, "condition", None)
    if condition is not None and not callable(condition):
        raise ValueError(f"{type(verifier).__name__}.condition must be a method condition(cache, proposals[N, 7]) "
                         f"-> cache, got {type(condition).__name__}")
