import os

from rover_drake.threads import default_threads  # the standard library only: torch is not imported yet

# torch threads: the cores actually free (2 on a quiet 2-core CI machine, 1 when another process holds a core;
# OpenMP threads on a busy core slowed torch 40-50x). Set before any test imports torch.
os.environ.setdefault("OMP_NUM_THREADS", str(default_threads()))

# Tests that name no base policy exercise the scripted one (fast, and its outcomes are known); the shipped
# Diffusion Policy's own tests name it. Subprocesses (determinism, Ray) inherit this.
os.environ.setdefault("ROVER_DRAKE_DEFAULT_POLICY", "scripted")


import pytest  # noqa: E402


@pytest.fixture
def saved_figures(monkeypatch):
    """{file name: matplotlib Figure} of every figure saved while the test runs, so that a test can read a plot's
    data back (bar heights, line data, titles) and compare it with the numbers the code reported."""
    from matplotlib.figure import Figure

    saved = {}
    save = Figure.savefig

    def recording(self, fname, *args, **kwargs):
        saved[os.path.basename(str(fname))] = self
        return save(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", recording)
    return saved
