"""Animated GIF of a traced episode (frames from the env's ``rgb_array`` render)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dpf_gym.evaluation.trace import Frame

__all__ = ["save_gif"]


def save_gif(
    frames: Sequence[Frame],
    path: Path,
    max_frames: int = 120,
    width_px: int | None = None,
    frame_duration_ms: int = 80,
) -> Path:
    """Write ``frames`` as a looping GIF.

    At most ``max_frames`` frames are kept (evenly subsampled, the last one always), each
    scaled to ``width_px`` wide (None: as rendered) and quantised to one shared 64-colour palette, which keeps a
    two-minute episode to a few MB. The last frame is held for a second.
    """
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write; trace the episode with frame_every set")
    keep = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round())
    images = []
    for index in keep.astype(int):
        image = Image.fromarray(np.asarray(frames[index].image, dtype=np.uint8))
        if width_px is not None and image.width != width_px:
            height = round(image.height * width_px / image.width)
            image = image.resize((width_px, height), Image.Resampling.LANCZOS)
        images.append(image)
    palette = images[-1].quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    paletted = [image.quantize(palette=palette, dither=Image.Dither.NONE) for image in images]
    durations = [frame_duration_ms] * (len(paletted) - 1) + [1000]
    paletted[0].save(
        path,
        save_all=True,
        append_images=paletted[1:],
        duration=durations,
        loop=0,
        optimize=True,
        disposal=1,
    )
    return path
