"""Writes the table-top texture (table_top.png): light wood with faint grain and a 10 cm grid of pencil lines.

The grid gives the wrist camera something to see move over the bare table. Run it after changing a colour; the
PNG is committed, so nothing runs this at import time.
"""

from pathlib import Path

import numpy as np


def table_top(size: int = 512, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = np.array([186, 143, 97], dtype=np.float64)
    y = np.arange(size)[:, None]
    # Faint, long-period grain: at 128 px a strong fine grain aliases into stripes that drown small objects.
    grain = 4.0 * np.sin(2 * np.pi * (y / 97.0 + 0.2 * np.sin(np.arange(size)[None, :] / 61.0)))
    noise = rng.normal(0.0, 1.5, size=(size, size))
    img = base[None, None, :] + (grain + noise)[..., None] * np.array([1.0, 0.8, 0.6])
    # The texture spans the 0.70 x 1.20 m top; lines every 10 cm in both directions.
    for frac in np.arange(0.1, 0.70, 0.1) / 0.70:
        img[:, int(frac * size) - 1:int(frac * size) + 1] *= 0.85
    for frac in np.arange(0.1, 1.20, 0.1) / 1.20:
        img[int(frac * size) - 1:int(frac * size) + 1, :] *= 0.85
    return np.clip(img, 0, 255).astype(np.uint8)


if __name__ == "__main__":
    import cv2

    out = Path(__file__).with_name("table_top.png")
    cv2.imwrite(str(out), cv2.cvtColor(table_top(), cv2.COLOR_RGB2BGR))
    print(f"wrote {out}")
