"""Contact sheet of a pattern dataset: what the pose networks will see, next to the source crop.

For each shown pattern: the left-image region it was sampled from (the stored box
grown to the pattern's 3:4 aspect, from the source dataset recorded in the
manifest), the depth channel and the gray channel, titled with the pose and the
detected flag. Uses matplotlib's Agg canvas directly (no pyplot state, no display).
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np

from stereohead.data import storage
from stereohead.data.patterns import PatternDataset, open_patterns
from stereohead.frontend.pattern import pattern_box
from stereohead.render.preview import default_indices

#: Patterns per row of the sheet (three panels each).
PER_ROW = 4


def source_crop(image: np.ndarray, box: np.ndarray) -> np.ndarray:
    """The image region a pattern of ``box`` samples (the box grown to 3:4), black outside the image.

    A box of -1s (nothing detected) gives the whole image.
    """
    if box[0] < 0:
        return image
    x0, y0, x1, y1 = (int(v) for v in np.round(pattern_box(box)))
    h, w = image.shape[:2]
    out = np.zeros((y1 - y0, x1 - x0, *image.shape[2:]), image.dtype)
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = image[sy0:sy1, sx0:sx1]
    return out


def _left_images(source_dir: Path, source_indices: list[int]) -> dict[int, np.ndarray] | None:
    """Left images of the given source samples, decoding only the ``left`` member of their shards.

    None when the source dataset cannot be read (moved, deleted): the sheet then
    shows the patterns alone.
    """
    from stereohead.data.renders import RenderDataset

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            source = RenderDataset(source_dir)
    except (OSError, ValueError):
        return None
    size = int(source.manifest["shard_size"])
    images: dict[int, np.ndarray] = {}
    for k in sorted({i // size for i in source_indices if i < len(source)}):
        rec = source.shard_records[k]
        a = storage.read_shard(source.path / rec["file"], sha256=rec["sha256"], fields=("left",))
        images.update({i: a["left"][i - rec["start"]] for i in source_indices if rec["start"] <= i < rec["stop"]})
    return images


def pattern_sheet(patterns_dir: str | os.PathLike, out_png: str | os.PathLike | None = None, n: int = 12,
                  source: str | os.PathLike | None = None) -> Path:
    """Write a PNG contact sheet of ``n`` patterns spread over a pattern dataset.

    Parameters
    ----------
    patterns_dir : path-like
        Pattern dataset folder.
    out_png : path-like, optional
        Output file (default ``patterns_dir/preview.png``); its folder is created.
    n : int
        Number of patterns shown.
    source : path-like, optional
        Rendered dataset to take the left images from (default: the manifest's source path).

    Returns
    -------
    Path
        The PNG written.

    Raises
    ------
    ValueError
        If the dataset has no pattern to show.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ds: PatternDataset = open_patterns(patterns_dir)
    indices = default_indices(len(ds), n)
    if not indices:
        raise ValueError(f"{ds.path} has no patterns to show")
    samples = [ds[i] for i in indices]
    source_dir = Path(source) if source is not None else Path((ds.source or {}).get("path", ""))
    images = _left_images(source_dir, [s.source_index for s in samples]) if str(source_dir) else None
    rows = math.ceil(len(samples) / PER_ROW)
    fig = Figure(figsize=(PER_ROW * 3 * 1.05, rows * 1.75 + 0.45), dpi=110)
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(rows, PER_ROW * 3, left=0.01, right=0.99, bottom=0.01,
                            top=1 - 0.45 / (rows * 1.75 + 0.45), wspace=0.06, hspace=0.45)
    for pos, sample in enumerate(samples):
        r, c = divmod(pos, PER_ROW)
        crop_ax, depth_ax, gray_ax = (fig.add_subplot(grid[r, 3 * c + k]) for k in range(3))
        image = images.get(sample.source_index) if images is not None else None
        if image is not None:
            crop_ax.imshow(source_crop(image, sample.box), interpolation="nearest")
        else:
            crop_ax.text(0.5, 0.5, "source\nnot found", ha="center", va="center", fontsize=6,
                         transform=crop_ax.transAxes)
        depth_ax.imshow(sample.pattern[ds.stored_channels.index("depth")], cmap="turbo", vmin=0, vmax=1,
                        interpolation="nearest")
        gray_ax.imshow(sample.pattern[ds.stored_channels.index("gray")], cmap="gray", vmin=0, vmax=1,
                       interpolation="nearest")
        for ax in (crop_ax, depth_ax, gray_ax):
            ax.set_axis_off()
        flag = "detected" if sample.detected else "NOT detected"
        crop_ax.set_title(f"#{sample.index} {flag}\npan {sample.pan:+.0f} tilt {sample.tilt:+.0f} "
                          f"roll {sample.roll:+.0f}", fontsize=6, loc="left",
                          color="black" if sample.detected else "red")
        if r == 0:
            depth_ax.set_title("depth", fontsize=6)
            gray_ax.set_title("gray", fontsize=6)
    settings = ds.manifest["settings"]
    crop = settings["crop"] + (f" ({settings['detector']})" if settings.get("detector") else "")
    detected = sum(int(rec.get("detected", 0)) for rec in ds.shard_records)
    fig.suptitle(f"{ds.path.name}: {len(ds)} patterns, crop {crop}, detected {detected}/{len(ds)}"
                 f"{'' if ds.complete else ' (incomplete)'}", fontsize=8,
                 y=1 - 0.08 / (rows * 1.75 + 0.45), va="top")
    out = ds.path / "preview.png" if out_png is None else Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out
