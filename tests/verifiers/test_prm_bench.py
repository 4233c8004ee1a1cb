"""`bench prm`: the paired peak fraction measures what it says, and the report carries it."""

import pytest
import torch

from rover_drake.bench.prm import benchmark_prm, paired_peak_fraction


def test_paired_fraction_reads_one_for_the_peak_gemm_and_half_for_twice_the_work():
    torch.set_num_threads(1)
    n, k = 384, 8  # k GEMMs a sample (~20 ms): one preemption on a busy host moves a sample little
    a, b = torch.randn(n, n), torch.randn(n, n)
    out = torch.empty(n, n)
    flops = k * 2.0 * n ** 3

    def gemms(count):
        return lambda: [torch.mm(a, b, out=out) for _ in range(count)]

    same = paired_peak_fraction(gemms(k), flops, rounds=9, n=n)
    # twice the GEMMs for the same claimed work: half the useful rate
    double = paired_peak_fraction(gemms(2 * k), flops, rounds=9, n=n)
    assert 0.7 < same["fraction"] < 1.4, same
    assert 0.25 < double["fraction"] < 0.75 * same["fraction"], (same, double)
    assert same["rounds"] == 9 and len(same["work_gflops"]) == len(same["peak_gflops"]) == 9
    lo, hi = same["fraction_range"]
    assert lo <= same["fraction"] <= hi
    with pytest.raises(ValueError, match="rounds must be >= 1"):
        paired_peak_fraction(lambda: None, flops, rounds=0)


def test_report_carries_the_paired_fraction_and_the_burst_form():
    r = benchmark_prm("tiny", candidates=(4, 16), threads=1, no_cache_max=4, feature_cache_max=4, repeats=1,
                      progress=False, paired_rounds=3)
    assert r["dtype"] == "auto" and r["dtype_chosen"] in ("fp32", "bf16")
    assert r["fp32_peak_fraction_paired"]["rounds"] == 3
    assert r["fp32_peak_fraction"] == r["fp32_peak_fraction_paired"]["fraction"] > 0
    assert r["fp32_peak_fraction_vs_burst_peak"] > 0
    assert [row["candidates"] for row in r["rows"]] == [4, 16]
