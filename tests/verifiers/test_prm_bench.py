"""`bench prm`: the paired peak fraction measures what it says, and the report carries it."""

import numpy as np
import pytest
import torch

import rover_drake.bench.prm as bench_prm
from rover_drake.bench.prm import benchmark_prm, paired_peak_fraction


def test_paired_fraction_on_a_clock_the_test_sets(monkeypatch):
    """With the timer replaced by known durations, the fraction is known exactly: a peak sample and a `work` call
    do the same FLOPs, so each round's fraction is t_peak / t_work, and the figure is their median."""
    n, k = 8, 3
    flops = k * 2.0 * n ** 3  # k GEMMs of n^3: a peak sample is k GEMMs too
    t_peak = [0.10, 0.20, 0.10, 0.10, 0.30]
    t_work = [0.20, 0.20, 0.40, 0.10, 0.30]
    clock = iter([t for pair in zip(t_peak, t_work) for t in pair])  # each round times the peak, then the work
    calls = []

    def work():
        calls.append("work")

    def fake_timed(fn):
        fn()
        return next(clock)

    monkeypatch.setattr(bench_prm, "_timed", fake_timed)
    r = paired_peak_fraction(work, flops, rounds=5, n=n)
    assert calls == ["work"] * 6  # a warm-up, then one per round
    assert r["gemms_per_peak_sample"] == k and r["rounds"] == 5
    np.testing.assert_allclose(r["peak_gflops"], [flops / t / 1e9 for t in t_peak], rtol=1e-12)
    np.testing.assert_allclose(r["work_gflops"], [flops / t / 1e9 for t in t_work], rtol=1e-12)
    # per round 0.5, 1, 0.25, 1, 1: the median 1, the range [0.25, 1]
    assert r["fraction"] == pytest.approx(1.0) and r["fraction_range"] == pytest.approx([0.25, 1.0])
    with pytest.raises(ValueError, match="rounds must be >= 1"):
        paired_peak_fraction(lambda: None, flops, rounds=0)


def test_paired_fraction_halves_for_twice_the_work():
    """Real GEMMs: the claimed work done twice over reads about half the fraction. The bounds are wide, for a busy
    shared host (measured on 2 cores at a load of 6: 0.81-1.13 for the same work, 0.43-0.63 of that for twice it)."""
    torch.set_num_threads(1)
    n, k = 384, 8  # k GEMMs a sample (~20 ms): one preemption on a busy host moves a sample little
    a, b = torch.randn(n, n), torch.randn(n, n)
    out = torch.empty(n, n)
    flops = k * 2.0 * n ** 3

    def gemms(count):
        return lambda: [torch.mm(a, b, out=out) for _ in range(count)]

    same = paired_peak_fraction(gemms(k), flops, rounds=9, n=n)
    double = paired_peak_fraction(gemms(2 * k), flops, rounds=9, n=n)
    assert 0.4 < same["fraction"] < 2.5, same
    assert 0.3 < double["fraction"] / same["fraction"] < 0.8, (same, double)
    assert same["rounds"] == 9 and len(same["work_gflops"]) == len(same["peak_gflops"]) == 9
    lo, hi = same["fraction_range"]
    assert lo <= same["fraction"] <= hi


def test_report_carries_the_paired_fraction_and_the_burst_form():
    r = benchmark_prm("tiny", candidates=(4, 16), threads=1, no_cache_max=4, feature_cache_max=4, repeats=1,
                      progress=False, paired_rounds=3)
    assert r["dtype"] == "auto" and r["dtype_chosen"] in ("fp32", "bf16")
    paired = r["fp32_peak_fraction_paired"]
    assert paired["rounds"] == 3
    lo, hi = r["fp32_peak_fraction_range"]
    assert 0 < lo <= r["fp32_peak_fraction"] <= hi
    # the paired rounds and the best-of timing are two measurements of the same fp32 scorer's rate: they agree to
    # the host's swings (measured 0.33-1.9 at a load of 6 on 2 cores), not to a unit or a factor of K
    assert 0.1 < float(np.median(paired["work_gflops"])) / r["fp32_achieved_gflops"] < 10, (paired, r)
    assert r["fp32_peak_fraction_vs_burst_peak"] > 0
    assert [row["candidates"] for row in r["rows"]] == [4, 16]
