"""Contact sheet of a dataset: a PNG for a person to check the renders at a glance.

One row per sample: left image, right image, ground-truth depth (colour map over a
robust range around the head), the head mask overlaid on the left image (with the
head box and 2-D landmarks), and the labels as text. Uses matplotlib's Agg canvas
directly (no pyplot state, no display needed).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from stereohead.data.renders import RenderDataset, Sample, open_dataset

COLUMNS = ("left", "right", "depth", "mask + landmarks", "labels")
_MASK_RGB = np.array([255, 40, 40], dtype=np.float32)
_MASK_ALPHA = 0.45


def default_indices(length: int, n: int) -> list[int]:
    """``n`` sample indices spread evenly over ``[0, length)`` (all of them if fewer)."""
    if length <= 0 or n <= 0:
        return []
    if length <= n:
        return list(range(length))
    return sorted({int(round(x)) for x in np.linspace(0, length - 1, n)})


def depth_range(depth: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """Robust colour range of a depth map: 2-98th percentile of the head, padded.

    Falls back to all finite pixels when the mask is empty, and to (0, 1) when
    nothing is finite.
    """
    values = depth[mask & np.isfinite(depth)]
    if values.size == 0:
        values = depth[np.isfinite(depth)]
    if values.size == 0:
        return 0.0, 1.0
    lo, hi = (float(v) for v in np.percentile(values, [2, 98]))
    pad = max(0.25 * (hi - lo), 0.02)  # at least 2 cm around the head
    return lo - pad, hi + pad


def mask_overlay(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The image with the mask blended in red."""
    out = image.astype(np.float32)
    out[mask] = (1 - _MASK_ALPHA) * out[mask] + _MASK_ALPHA * _MASK_RGB
    return out.round().astype(np.uint8)


def label_text(sample: Sample, depth_lo: float, depth_hi: float) -> str:
    """The text column of a row."""
    return (f"#{sample.index}   identity {sample.identity}\n"
            f"pan {sample.pan:+.1f}°  tilt {sample.tilt:+.1f}°  roll {sample.roll:+.1f}°\n"
            f"{sample.lighting}, {sample.lux:.0f} lx\n"
            f"{sample.scenario}, seq {sample.sequence} frame {sample.frame}\n"
            f"depth {depth_lo:.2f}–{depth_hi:.2f} m")


def _draw_row(axes: Sequence, sample: Sample, cmap) -> None:
    """Fill one row of axes with a sample's images and labels."""
    lo, hi = depth_range(sample.depth, sample.mask)
    axes[0].imshow(sample.left, interpolation="nearest")
    axes[1].imshow(sample.right, interpolation="nearest")
    axes[2].imshow(np.ma.masked_invalid(sample.depth), cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
    axes[3].imshow(mask_overlay(sample.left, sample.mask), interpolation="nearest")
    x0, y0, x1, y1 = (int(v) for v in sample.head_box)
    if x0 >= 0:
        axes[3].plot([x0 - 0.5, x1 - 0.5, x1 - 0.5, x0 - 0.5, x0 - 0.5],
                     [y0 - 0.5, y0 - 0.5, y1 - 0.5, y1 - 0.5, y0 - 0.5], color="yellow", lw=0.8)
    if len(sample.landmarks_2d):
        axes[3].scatter(sample.landmarks_2d[:, 0], sample.landmarks_2d[:, 1], s=4, c="cyan", linewidths=0)
    h, w = sample.left.shape[:2]
    for ax in axes[:4]:
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_axis_off()
    axes[4].set_axis_off()
    axes[4].text(0.02, 0.5, label_text(sample, lo, hi), va="center", ha="left", fontsize=7,
                 family="monospace", transform=axes[4].transAxes)


def contact_sheet(dataset: RenderDataset | str | os.PathLike, out_png: str | os.PathLike,
                  indices: Sequence[int] | None = None, n: int = 8) -> Path:
    """Write a contact sheet PNG of some samples.

    Parameters
    ----------
    dataset : RenderDataset or path-like
        The dataset, or its folder.
    out_png : path-like
        Output PNG file (its folder is created).
    indices : sequence of int, optional
        Samples to show, one row each; default ``n`` samples spread over the dataset.
    n : int
        Number of rows when ``indices`` is not given.

    Returns
    -------
    Path
        ``out_png``.

    Raises
    ------
    ValueError
        If there is no sample to show.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ds = dataset if isinstance(dataset, RenderDataset) else open_dataset(dataset)
    rows = list(indices) if indices is not None else default_indices(len(ds), n)
    if not rows:
        raise ValueError(f"{ds.path} has no samples to show")
    samples = [ds[i] for i in rows]
    h, w = samples[0].left.shape[:2]
    col_in = 2.0
    row_in = col_in * h / w + 0.1
    fig = Figure(figsize=(col_in * 4 + 2.6, row_in * len(rows) + 0.5), dpi=110)
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(len(rows), 5, width_ratios=[1, 1, 1, 1, 1.3], left=0.01, right=0.99,
                            bottom=0.01, top=1 - 0.45 / (row_in * len(rows) + 0.5), wspace=0.03, hspace=0.08)
    cmap = colormaps["turbo"].with_extremes(bad="black")
    for r, sample in enumerate(samples):
        axes = [fig.add_subplot(grid[r, c]) for c in range(5)]
        _draw_row(axes, sample, cmap)
        if r == 0:
            for ax, title in zip(axes, COLUMNS):
                ax.set_title(title, fontsize=8)
    fig.suptitle(f"{ds.path.name}: {len(ds)} samples{'' if ds.complete else ' (incomplete)'}",
                 fontsize=9, y=1 - 0.08 / (row_in * len(rows) + 0.5), va="top")
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out


def preview(path: str | os.PathLike, out: str | os.PathLike | None = None, n: int = 8) -> Path:
    """Contact sheet of ``n`` samples of the dataset at ``path`` (default ``path/preview.png``)."""
    path = Path(path)
    return contact_sheet(open_dataset(path), path / "preview.png" if out is None else out, n=n)
