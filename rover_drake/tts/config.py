"""Test-time-scaling settings (Algorithm 1 of the RoVer paper) with documented defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rover_drake.fields import check_fields

MODES = ("dg", "random")


@dataclass(frozen=True)
class TtsConfig:
    """How RoVer expands and selects candidates at one control tick.

    Attributes:
        num_proposals: N, base-policy proposals per tick. Default 8 is ours: the paper gives no N, M or alpha;
            8 proposals keep one batched policy call cheap on a CPU, and K = N + M = 32 is the budget our loop runs
            faster than real time with on 2 cores (README, bench loop).
        num_expansions: M, extra candidates split across the N proposals (default 24, ours, 3 per proposal);
            0 is Best-of-N (no directions are asked for then).
        mode: "dg" (direction-guided cone sampling, Algorithm 1) or "random" (Gaussian N(0, expansion_sigma^2 I6), the
            paper's unguided baseline).
        alpha: angular bound of the cone around the PRM direction, radians (default 30 degrees, ours: wide enough
            to absorb the measured direction error of our PRMs, narrow enough to stay on the "better" side).
        expansion_sigma: the test-time expansion magnitude scale in normalized action units. The paper uses the
            PRM's training sigma_base (0.1, appendix A.2) here; loops built from settings default to the loaded
            checkpoint's `sigma_base`.
        refine_rounds: extra rounds that expand M candidates around the current best with its direction and keep
            the best (0 = Algorithm 1 as written).
        clip: clip every candidate's pose (the N proposals' too) to [-1, 1] before scoring, so that the scored
            action is the executed one. Clipping distorts a cone that crosses a bound: for a proposal at +1 with an
            outward direction the mean step shrinks (0.080 -> 0.052 in one measurement), so the diagnostics count
            the candidates it changed (`clipped`). With clip=False the candidates are scored as drawn and only the
            executed action is clipped. The gripper always carries the in-range vote.
        chunk_score_steps: S, how many steps of a chunked proposal its candidates are judged by (1 = the paper's
            first-action scoring). With S > 1 a candidate's score is the mean PRM reward of itself and of the next
            S - 1 steps of its parent chunk, all scored at this tick's observation: the chosen chunk runs for Ta
            steps, and the first action alone does not say which chunk is better (the paper's chunk-step mismatch,
            its Q2). Ours; the per-step PRM judges a later step against this tick's state, a proxy that holds while
            the expert's action changes slowly. Not combinable with refine_rounds.
    """

    num_proposals: int = 8
    num_expansions: int = 24
    mode: str = "dg"
    alpha: float = math.radians(30.0)
    expansion_sigma: float = 0.1
    refine_rounds: int = 0
    clip: bool = True
    chunk_score_steps: int = 1

    def __post_init__(self) -> None:
        check_fields(self)  # types first: "TtsConfig.alpha must be a number, got 'wide'"
        if int(self.num_proposals) != self.num_proposals or self.num_proposals < 1:
            raise ValueError(f"num_proposals (N) must be an integer >= 1, got {self.num_proposals!r}")
        if int(self.num_expansions) != self.num_expansions or self.num_expansions < 0:
            raise ValueError(f"num_expansions (M) must be an integer >= 0, got {self.num_expansions!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not (math.isfinite(self.alpha) and 0.0 <= self.alpha <= math.pi):
            raise ValueError(f"alpha must be an angle in [0, pi] radians, got {self.alpha!r}")
        if not (math.isfinite(self.expansion_sigma) and self.expansion_sigma >= 0.0):
            raise ValueError(f"expansion_sigma must be a finite number >= 0, got {self.expansion_sigma!r}")
        if int(self.refine_rounds) != self.refine_rounds or self.refine_rounds < 0:
            raise ValueError(f"refine_rounds must be an integer >= 0, got {self.refine_rounds!r}")
        if int(self.chunk_score_steps) != self.chunk_score_steps or self.chunk_score_steps < 1:
            raise ValueError(f"chunk_score_steps must be an integer >= 1, got {self.chunk_score_steps!r}")
        if self.chunk_score_steps > 1 and self.refine_rounds > 0:
            raise ValueError("chunk_score_steps > 1 scores whole chunks; refine_rounds > 0 refines single actions: "
                             "use one or the other")

    @property
    def num_candidates(self) -> int:
        """K = N + M, the candidates scored in the main batched call."""
        return self.num_proposals + self.num_expansions
