"""MP4s of episodes: both cameras side by side, one frame per control tick.

    recorder = CameraRecorder()
    run_episode(loop, seed=3, on_tick=recorder)
    write_video("run.mp4", recorder.frames, fps=1.0 / loop.control_period)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rover_drake.interfaces import CAMERAS


class CameraRecorder:
    """An `on_tick` hook for `run_episode`: keeps each tick's camera images (the loop's exported
    `<camera>.rgb_image` ports), concatenated side by side in `frames`."""

    def __init__(self, cameras=CAMERAS) -> None:
        self.cameras = tuple(cameras)
        self.frames: list[np.ndarray] = []

    def __call__(self, k, loop, context) -> None:
        images = [np.asarray(loop.diagram.GetOutputPort(f"{c}.rgb_image").Eval(context).data)[:, :, :3]
                  for c in self.cameras]
        self.frames.append(np.concatenate(images, axis=1))


def write_video(path, frames, fps: float, scale: int = 3) -> None:
    """Frames (RGB uint8 [H, W, 3]) as an MP4 (OpenCV, mp4v), each pixel scaled up `scale` times."""
    import cv2

    if not frames:
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(Path(path)), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w * scale, h * scale))
    if not writer.isOpened():
        raise ValueError(f"OpenCV cannot write an MP4 to {path}")
    try:
        for f in frames:
            big = cv2.resize(np.ascontiguousarray(f), (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
            writer.write(cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
