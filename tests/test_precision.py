"""The scoring-dtype policy (rover_drake/precision.py) and the thread default (rover_drake/threads.py)."""

import pytest
import torch

from rover_drake import threads
from rover_drake import precision
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

AVX2_ONLY = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B12
flags\t\t: fpu vme sse sse2 avx avx2 fma f16c bmi2
processor\t: 1
model name\t: AMD EPYC 7B12
flags\t\t: fpu vme sse sse2 avx avx2 fma f16c bmi2 avx512_bf16
"""
AVX512_NO_BF16 = "model name\t: Intel(R) Xeon(R) Platinum 8259CL\nflags\t\t: avx2 avx512f avx512bw avx512_vnni\n"
WITH_AVX512_BF16 = "model name\t: AMD EPYC 9R14\nflags\t\t: avx2 avx512f avx512_bf16 avx512_vnni\n"
WITH_AMX = "model name\t: Intel(R) Xeon(R) Platinum 8488C\nflags\t\t: avx2 avx512f amx_tile amx_bf16 amx_int8\n"


@pytest.mark.parametrize("text, native", [(AVX2_ONLY, []), (AVX512_NO_BF16, []),
                                          (WITH_AVX512_BF16, ["avx512_bf16"]), (WITH_AMX, ["amx_bf16"])])
def test_cpuinfo_flags(text, native):
    info = precision.parse_cpuinfo(text)
    assert precision.native_bf16_flags(info["flags"]) == native
    assert info["model_name"] and "bf16" not in info["model_name"]


def test_only_the_first_flags_line_counts():
    # AVX2_ONLY's second processor lists avx512_bf16; the first line decides (all cores are alike)
    assert "avx512_bf16" not in precision.parse_cpuinfo(AVX2_ONLY)["flags"]
    assert precision.parse_cpuinfo("")["flags"] == set()


def _fake_cpu(monkeypatch, text):
    monkeypatch.setattr(precision, "_read_cpuinfo", lambda path="/proc/cpuinfo": text)
    precision.cpu_has_native_bf16.cache_clear()


@pytest.fixture(autouse=True)
def _fresh_detector():
    precision.cpu_has_native_bf16.cache_clear()
    yield
    precision.cpu_has_native_bf16.cache_clear()


@pytest.mark.parametrize("text, expected", [(AVX2_ONLY, torch.float32), (AVX512_NO_BF16, torch.float32),
                                            (WITH_AVX512_BF16, torch.bfloat16), (WITH_AMX, torch.bfloat16)])
def test_auto_follows_the_cpu_flags(monkeypatch, text, expected):
    _fake_cpu(monkeypatch, text)
    assert precision.resolve_dtype("auto", "cpu") == expected
    assert precision.resolve_dtype(None, "cpu") == expected
    d = precision.describe_cpu("auto")
    assert d["dtype_chosen"] == {torch.float32: "fp32", torch.bfloat16: "bf16"}[expected]
    assert d["cpu_capability"] == torch.backends.cpu.get_cpu_capability()


def test_no_cpuinfo_falls_back_to_the_timed_probe(monkeypatch):
    _fake_cpu(monkeypatch, None)
    monkeypatch.setattr(precision, "probe_bf16_slowdown", lambda: 400.0)  # emulated bf16
    assert precision.resolve_dtype("auto", "cpu") == torch.float32
    _fake_cpu(monkeypatch, None)
    monkeypatch.setattr(precision, "probe_bf16_slowdown", lambda: 0.6)
    assert precision.resolve_dtype("auto", "cpu") == torch.bfloat16


def test_cpu_model_name_reads_the_first_model_line(monkeypatch):
    text = "processor : 0\nmodel name : AMD EPYC 7B13\nflags : avx2\n\nprocessor : 1\nmodel name : other\n"
    monkeypatch.setattr(precision, "_read_cpuinfo", lambda: text)
    assert precision.cpu_model_name() == "AMD EPYC 7B13"
    monkeypatch.setattr(precision, "_read_cpuinfo", lambda: None)
    assert precision.cpu_model_name() == "unknown"


def test_probe_measures_a_ratio():
    assert precision.probe_bf16_slowdown(n=32, repeats=2) > 0


def test_explicit_dtypes_ignore_the_detector(monkeypatch):
    _fake_cpu(monkeypatch, AVX2_ONLY)
    for name in ("fp32", "float32", "FP32", torch.float32):
        assert precision.resolve_dtype(name, "cpu") == torch.float32
    for name in ("bf16", "bfloat16", " BF16 ", torch.bfloat16):
        assert precision.resolve_dtype(name, "cpu") == torch.bfloat16


@pytest.mark.parametrize("bad", ["fp16", "half", "", "float", torch.float16, torch.float64, 32])
def test_bad_dtypes_raise(bad):
    with pytest.raises(ValueError, match="dtype"):
        precision.resolve_dtype(bad, "cpu")
    with pytest.raises(ValueError, match="dtype"):
        RoVerPrm(PrmConfig.preset("tiny"), device="cpu", dtype=bad)


def test_model_default_dtype_is_resolved_once(monkeypatch):
    _fake_cpu(monkeypatch, AVX2_ONLY)
    model = RoVerPrm(PrmConfig.preset("tiny"), device="cpu")
    assert model.prm_dtype == "auto" and model.compute_dtype == torch.float32
    _fake_cpu(monkeypatch, WITH_AMX)
    assert model.compute_dtype == torch.float32  # resolved once
    model.set_dtype("auto")
    assert model.compute_dtype == torch.bfloat16
    model.set_dtype("fp32")
    assert model.compute_dtype == torch.float32


def test_default_threads_counts_free_cores():
    assert threads.default_threads(cores=2, load_1min=1.1) == 1
    assert threads.default_threads(cores=2, load_1min=0.2) == 2
    assert threads.default_threads(cores=2, load_1min=5.0) == 1
    assert threads.default_threads(cores=16, load_1min=3.6) == 12
    assert 1 <= threads.default_threads() <= threads.available_cores()
