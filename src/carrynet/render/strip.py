"""The strip under the scene: ``T_s(t)`` and ``D̂(t)`` over the clip with the congested phase
shaded, a cursor at the frame's time (what is still to come is faded), and each robot's
command age as a bar.

The plot is drawn once with matplotlib (Agg, no pyplot state); each frame only copies it, fades
the columns after the cursor and draws the age bars with Pillow. The axes sit at the fixed
fractions :data:`AXES` of the strip, so time ``t`` is at column
``width * (left + w (t - t0) / (t1 - t0))`` (:meth:`Strip.column`).
"""

from __future__ import annotations

import math

import numpy as np

from carrynet.profiles import Phase
from carrynet.render.text import font, font_px, text_at

#: The plot's axes as fractions of the strip: (left, bottom, width, height); the age bars use
#: the part right of it.
AXES = (0.075, 0.26, 0.625, 0.60)
#: Fill of the congested phase (RGB in [0, 1]) and its opacity over the white axes.
CONGESTED_RGB, CONGESTED_ALPHA = (0.85, 0.25, 0.20), 0.20
TS_RGB, DHAT_RGB = (0.10, 0.30, 0.75), (0.55, 0.20, 0.65)
LEADER_RGB, FOLLOWER_RGB, STALE_RGB = (230, 115, 0), (51, 102, 204), (200, 40, 30)
#: Opacity of white laid over the plot after the cursor.
FUTURE_FADE = 0.65


def congested_phase(phases: tuple[Phase, ...]) -> int | None:
    """Index of the congested phase: the one with the largest mean base delay
    ``exp_mean + (jitter_lo + jitter_hi) / 2`` (ties: the larger extra loss, then the first),
    or ``None`` when no phase is worse than the first (for example a single phase)."""
    if len(phases) < 2:
        return None

    def badness(ph: Phase) -> tuple[float, float]:
        return (ph.exp_mean_s + (ph.jitter_lo_s + ph.jitter_hi_s) / 2.0, ph.extra_loss)

    worst = max(range(len(phases)), key=lambda k: (badness(phases[k]), -k))
    return worst if badness(phases[worst]) > badness(phases[0]) else None


def phase_spans(
    phases: tuple[Phase, ...], t0_s: float, t1_s: float
) -> list[tuple[int, float, float]]:
    """``(phase index, start, end)`` of every phase that overlaps ``[t0_s, t1_s]``, clipped."""
    out = []
    for k, ph in enumerate(phases):
        end = phases[k + 1].start_s if k + 1 < len(phases) else math.inf
        a, b = max(ph.start_s, t0_s), min(end, t1_s)
        if b > a:
            out.append((k, a, b))
    return out


class Strip:
    """The strip of one clip, ``height_px`` x ``width_px``.

    t_s, ts_s, dhat_s: (T,) the trace's time, ``T_s`` and ``D̂`` (nan before the first
    delay sample); window_s: the clip's ``(t0, t1)``; d_max_s: the deadline (dashed).
    """

    def __init__(
        self,
        t_s: np.ndarray,
        ts_s: np.ndarray,
        dhat_s: np.ndarray,
        phases: tuple[Phase, ...],
        window_s: tuple[float, float],
        d_max_s: float,
        width_px: int,
        height_px: int,
    ) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.t0_s, self.t1_s = map(float, window_s)
        self.width_px, self.height_px, self.d_max_s = width_px, height_px, d_max_s
        dpi = 100
        fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
        fig.patch.set_facecolor("white")
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes(AXES)
        shown = (t_s >= self.t0_s - 1e-9) & (t_s <= self.t1_s + 1e-9)
        t, ts_ms, dh_ms = t_s[shown], 1e3 * ts_s[shown], 1e3 * dhat_s[shown]
        top = max(1.25e3 * d_max_s, 1.1 * float(np.nanmax(np.r_[ts_ms, dh_ms, 0.0])))
        ax.set_xlim(self.t0_s, self.t1_s)
        ax.set_ylim(0.0, top)
        hot = congested_phase(phases)
        for k, a, b in phase_spans(phases, self.t0_s, self.t1_s):
            if k == hot:
                ax.axvspan(a, b, color=CONGESTED_RGB, alpha=CONGESTED_ALPHA, lw=0)
            if a > self.t0_s:
                ax.axvline(a, color="0.55", lw=0.8)
            name = phases[k].name or f"phase {k + 1}"
            ax.text(a + 0.01 * (self.t1_s - self.t0_s), 0.97 * top, name, va="top", fontsize=9,
                    color="0.25")  # fmt: skip
        ax.axhline(1e3 * d_max_s, color="0.35", lw=0.8, ls="--")
        ax.plot(t, ts_ms, color=TS_RGB, lw=1.4, drawstyle="steps-post", label="$T_s$")
        ax.plot(t, dh_ms, color=DHAT_RGB, lw=1.4, drawstyle="steps-post", label=r"$\hat D$")
        ax.plot([], [], color="0.35", lw=0.8, ls="--", label="$D_{max}$")
        ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=9, ncol=3,
                  frameon=False, borderpad=0.0, handlelength=1.2, columnspacing=0.8)  # fmt: skip
        ax.set_ylabel("ms", fontsize=9, labelpad=1)
        ax.set_xlabel("t (s)", fontsize=9, labelpad=0)
        ax.tick_params(labelsize=9, length=2, pad=1)
        canvas.draw()
        self.base = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        x0, y1 = ax.transAxes.transform((0.0, 0.0))
        x1, y0 = ax.transAxes.transform((1.0, 1.0))
        # pixel rows of the axes box (matplotlib counts rows from the bottom)
        self.rows = (int(round(height_px - y0)), int(round(height_px - y1)))
        self.cols = (int(round(x0)), int(round(x1)))
        self.font = font(max(12, height_px // 12))

    @staticmethod
    def key_rgb() -> list[tuple[int, int, int]]:
        """The strip's flat colours (0-255), as drawn and faded: the congested band, the
        curves, the bars."""
        white = np.array([255.0, 255.0, 255.0])
        band = white * (1 - CONGESTED_ALPHA) + 255 * np.array(CONGESTED_RGB) * CONGESTED_ALPHA
        flat = [band, 255 * np.array(TS_RGB), 255 * np.array(DHAT_RGB)]
        faded = [c * (1 - FUTURE_FADE) + 255 * FUTURE_FADE for c in flat]
        bars = [LEADER_RGB, FOLLOWER_RGB, STALE_RGB]
        return [tuple(int(v) for v in np.round(c)) for c in [*flat, *faded]] + bars

    def column(self, t_s: float) -> int:
        """Pixel column of time ``t_s`` (in the axes)."""
        left, _, w, _ = AXES
        frac = (t_s - self.t0_s) / (self.t1_s - self.t0_s)
        return int(round(self.width_px * (left + w * frac)))

    def at(self, t_s: float, age_s: np.ndarray, leader: int) -> np.ndarray:
        """The strip at ``t_s`` (height, width, 3) uint8, with robot ``i``'s command age
        ``age_s[i]`` (``inf`` before its first packet; the leader's own is 0)."""
        from PIL import Image, ImageDraw

        img = self.base.copy()
        c = min(max(self.column(t_s), self.cols[0]), self.cols[1] - 1)
        r0, r1 = self.rows
        fut = img[r0:r1, c + 1 : self.cols[1]].astype(np.float32)
        img[r0:r1, c + 1 : self.cols[1]] = (fut * (1 - FUTURE_FADE) + 255 * FUTURE_FADE).astype(
            np.uint8
        )
        img[r0:r1, c] = (20, 20, 20)
        pil = Image.fromarray(img)
        self._ages(ImageDraw.Draw(pil), age_s, leader)
        return np.asarray(pil)

    def _ages(self, draw, age_s: np.ndarray, leader: int) -> None:
        """Command-age bars right of the plot: full bar = ``2 D_max``, red past ``D_max``; a
        scale under them (0, ``D_max`` and ``2 D_max`` in ms, ``D_max`` named)."""
        n = age_s.shape[0]
        x0 = int(self.width_px * (AXES[0] + AXES[2])) + 14
        x_text = self.width_px - 58
        bar0, bar1 = x0 + 26, x_text - 6
        top, bottom = 6, self.height_px - 6
        text_at(draw, (x0, 2), "command age", self.font, fill=(60, 60, 60))
        top += font_px(self.font) + 2
        bottom = self._age_scale(draw, bar0, bar1, bottom)
        row = (bottom - top) / max(n, 1)
        full_s = 2.0 * self.d_max_s
        x_dmax = bar0 + (bar1 - bar0) * self.d_max_s / full_s
        for i in range(n):
            y = top + i * row
            yc = y + row / 2
            h = max(2.0, min(row * 0.6, 14.0))
            text_at(draw, (x0, yc), f"r{i}", self.font, "lm", fill=(0, 0, 0))
            draw.rectangle([bar0, yc - h / 2, bar1, yc + h / 2], outline=(170, 170, 170))
            a = float(age_s[i])
            if i == leader:
                label, frac = "leader", 0.0
            elif not math.isfinite(a):
                label, frac = "none", 0.0
            else:
                label, frac = f"{1e3 * a:.0f} ms", min(a / full_s, 1.0)
            xe = bar0 + (bar1 - bar0) * frac
            colour = LEADER_RGB if i == leader else FOLLOWER_RGB
            draw.rectangle([bar0, yc - h / 2, min(xe, x_dmax), yc + h / 2], fill=colour)
            if xe > x_dmax:
                draw.rectangle([x_dmax, yc - h / 2, xe, yc + h / 2], fill=STALE_RGB)
            text_at(draw, (x_text, yc), label, self.font, "lm", fill=(0, 0, 0))
        draw.line([x_dmax, top, x_dmax, bottom], fill=(90, 90, 90), width=1)

    def _age_scale(self, draw, bar0: float, bar1: float, bottom: float) -> float:
        """The age bars' axis at the strip's bottom: ticks at 0, ``D_max`` and ``2 D_max``,
        "0" and ``2 D_max`` in ms at the ends, "D_max = ... ms" under the middle tick; returns
        the bottom left for the bars."""
        size = font_px(self.font)
        y_axis = bottom - 2 * size - 4
        draw.line([bar0, y_axis, bar1, y_axis], fill=(90, 90, 90), width=1)
        dmax_ms = 1e3 * self.d_max_s
        x_dmax = bar0 + (bar1 - bar0) / 2
        for x in (bar0, x_dmax, bar1):
            draw.line([x, y_axis, x, y_axis + 3], fill=(90, 90, 90), width=1)
        text_at(draw, (bar0, y_axis + 4), "0", self.font, "la", fill=(60, 60, 60))
        text_at(draw, (bar1, y_axis + 4), f"{2 * dmax_ms:.0f} ms", self.font, "ra",
                fill=(60, 60, 60))  # fmt: skip
        text_at(draw, (x_dmax, y_axis + 5 + size), f"D_max = {dmax_ms:.0f} ms", self.font, "ma",
                fill=(60, 60, 60))  # fmt: skip
        return y_axis - 3
