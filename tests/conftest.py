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


@pytest.fixture
def video_check():
    """`video_check(path, task, condition, seed, ticks)`: the MP4 has `ticks` frames, and its first frame, scaled
    back down, is the cameras' image at that scene's start (overhead | wrist, as the loop renders it, built here
    from its own loop), within the codec's loss; another scene's start is far from it."""
    import numpy as np

    def first_image(task, condition, seed):
        from rover_drake.rollout.settings import LoopSettings, make_loop

        loop, _ = make_loop(LoopSettings(task=task, condition=condition, policy="scripted", rover=False),
                            scene_seed=seed)
        obs = loop.diagram.GetOutputPort("observation").Eval(loop.create_context(seed))
        return np.concatenate([obs["overhead"], obs["wrist"]], axis=1).astype(np.float64)

    def check(path, task, condition, seed, ticks):
        import cv2

        cap = cv2.VideoCapture(str(path))
        frames = []
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
        cap.release()
        assert len(frames) == ticks, (path, len(frames))
        want = first_image(task, condition, seed)
        h, w = want.shape[:2]
        scale = frames[0].shape[0] // h
        assert frames[0].shape[:2] == (h * scale, w * scale), frames[0].shape
        # each pixel was written as a scale x scale block: its mean is the pixel, up to the codec's loss
        got = frames[0].reshape(h, scale, w, scale, 3).mean(axis=(1, 3))
        err = np.abs(got - want).mean()
        other = np.abs(got - first_image(task, condition, seed + 1)).mean()
        assert err < 5.0 and other > 2 * err, (path, err, other)  # measured 2.7 and 14-16
        return err, other

    return check
