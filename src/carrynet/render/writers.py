"""The video files: MP4 through imageio-ffmpeg (H.264), GIF through Pillow with one palette
and, after the first frame, only the pixels that changed (the rest transparent)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from carrynet.errors import ConfigError, SimulationError


def writer(
    out: Path,
    fps: int,
    key_rgb: tuple[tuple[int, int, int], ...] = (),
    sample: np.ndarray | None = None,
):
    """A ``(append(frame), close())`` pair for ``.mp4`` or ``.gif``. A GIF has one palette:
    the colours of its first frame over the image ``sample`` (H, W, 3; same width), and the
    colours ``key_rgb`` exactly."""
    suffix = out.suffix.lower()
    if suffix == ".mp4":
        import imageio.v2 as iio
        import imageio_ffmpeg

        os.environ.setdefault("IMAGEIO_FFMPEG_EXE", imageio_ffmpeg.get_ffmpeg_exe())
        w = iio.get_writer(
            out,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            macro_block_size=16,
            quality=7,
        )
        return w.append_data, w.close
    if suffix == ".gif":
        return _gif_writer(out, fps, key_rgb, sample)
    raise ConfigError(f"--out must end in .mp4 or .gif, got {out.name!r}")


#: The GIF palette index that means "as in the previous frame" (transparent).
_KEEP = 255


def _gif_writer(out: Path, fps: int, key_rgb, sample):
    """The GIF half of :func:`writer`: one palette (``_KEEP`` reserved); every frame after
    the first stores only the pixels that changed, the rest transparent over the frame
    before (so a moving camera over a flat ground stays small)."""
    from PIL import Image

    frames: list = []
    state: dict = {}

    def append(a: np.ndarray) -> None:
        if not state:
            seen = a if sample is None else np.vstack([a, sample])
            n_free = _KEEP - len(key_rgb)
            rgb = Image.fromarray(seen).quantize(colors=n_free).getpalette()[: 3 * n_free]
            rgb += [0] * (3 * n_free - len(rgb)) + [c for k in key_rgb for c in k]
            state["nearest"] = Nearest(np.array(rgb).reshape(-1, 3))
            state["rgb"] = rgb + rgb[:3]  # index _KEEP (transparent): never chosen
        shown = state["nearest"](a)
        idx = shown
        if "prev" in state:
            idx = np.where(shown == state["prev"], _KEEP, shown).astype(np.uint8)
        state["prev"] = shown
        img = Image.frombytes("P", (idx.shape[1], idx.shape[0]), np.ascontiguousarray(idx))
        img.putpalette(state["rgb"])
        frames.append(img)

    def close() -> None:
        if not frames:
            raise SimulationError("no frames to write")
        frames[0].save(
            out,
            save_all=True,
            append_images=frames[1:],
            duration=max(10, int(round(1000 / fps / 10)) * 10),
            loop=0,
            optimize=False,
            disposal=1,
            transparency=_KEEP,
        )

    return append, close


class Nearest:
    """Maps RGB images (H, W, 3) uint8 to the index (H, W) of the nearest colour of a palette
    (K, 3) (Euclidean; the first on a tie), remembering every colour met in a table."""

    def __init__(self, palette_rgb: np.ndarray) -> None:
        self.rgb = palette_rgb.astype(np.int32)
        self.table = np.full(1 << 24, -1, dtype=np.int16)

    def __call__(self, a: np.ndarray) -> np.ndarray:
        a = a.astype(np.int32)
        codes = (a[..., 0] << 16) | (a[..., 1] << 8) | a[..., 2]
        idx = self.table[codes]
        if np.any(idx < 0):
            new = np.unique(codes[idx < 0])
            for lo in range(0, new.size, 4096):
                u = new[lo : lo + 4096]
                cols = np.stack([u >> 16, (u >> 8) & 255, u & 255], axis=-1)
                d = ((cols[:, None, :] - self.rgb[None, :, :]) ** 2).sum(axis=-1)
                self.table[u] = np.argmin(d, axis=1)
            idx = self.table[codes]
        return idx.astype(np.uint8)
