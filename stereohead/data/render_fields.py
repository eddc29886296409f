"""What a rendered sample holds: its fields, its class image, and the checks that stack samples for a shard.

:data:`SAMPLE_FIELDS` is the one schema of a rendered sample (the renderer's sample dicts, the
shard members, the reader's :class:`~stereohead.data.renders.Sample`); :func:`sample_columns`
checks a shard's sample dicts against it and gathers them, padded to the dataset's stored image
size, into the columns :func:`stack_columns` stacks. The folder format around them (manifest,
shard files, writer and reader) is :mod:`stereohead.data.renders`.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from stereohead.data import storage
from stereohead.data.storage import as_array, as_float, as_int, json_default

__all__ = ["SAMPLE_FIELDS", "REQUIRED_FIELDS", "head_box_from_mask", "classes_from_mask", "CLASS_BACKGROUND",
           "CLASS_HEAD", "CLASS_BODY", "CLASS_UNLABELLED", "sample_columns", "stack_columns"]

#: Per-sample schema: what the renderer hands to :func:`write_shard` for each sample.
#: ``H, W`` are the rig's ``height, width``; ``L = len(landmark_names)``.
#: ``stored`` is the little-endian dtype in the shard file (stacked over samples).
SAMPLE_FIELDS: dict[str, dict[str, Any]] = {
    "left": {"dtype": "uint8", "shape": ["H", "W", 3], "stored": "|u1",
             "doc": "left (reference) camera image, RGB"},
    "right": {"dtype": "uint8", "shape": ["H", "W", 3], "stored": "|u1",
              "doc": "second camera image, RGB (below the left one for a vertical rig)"},
    "depth": {"dtype": "float32", "shape": ["H", "W"], "stored": "<f4",
              "doc": "left-camera z in metres, NaN where no surface; any float dtype is cast "
                     "to float32. Disparity is not stored: the reader computes it with "
                     "StereoRig.depth_to_disparity"},
    "mask": {"dtype": "bool", "shape": ["H", "W"], "stored": "|b1",
             "doc": "head pixels in the left image (bool, or integers 0/1)"},
    "classes": {"dtype": "uint8", "shape": ["H", "W"], "stored": "|u1", "optional": True,
                "doc": "per-pixel class of the left image: 0 background, 1 head (hair, eyes and glasses "
                       "included; equals mask), 2 body (neck below the head, arms, hands, clothes), "
                       "255 unlabelled; default (and in datasets written before it): 1 on the mask, "
                       "255 elsewhere"},
    "pose": {"dtype": "float32", "shape": [3], "stored": "<f4",
             "doc": "head pose pan, tilt, roll in degrees (stereohead.pose convention)"},
    "landmarks_3d": {"dtype": "float32", "shape": ["L", 3], "stored": "<f4",
                     "doc": "landmarks in the left-camera frame, metres, order of landmark_names"},
    "landmarks_2d": {"dtype": "float32", "shape": ["L", 2], "stored": "<f4",
                     "doc": "landmarks in left-image pixels (x, y), order of landmark_names"},
    "identity": {"dtype": "int", "shape": [], "stored": "<i8", "doc": "head identity id"},
    "lighting": {"dtype": "str", "shape": [], "stored": "<U", "doc": "lighting preset name"},
    "lux": {"dtype": "float", "shape": [], "stored": "<f8", "doc": "illuminance at the head, lux"},
    "scenario": {"dtype": "str", "shape": [], "stored": "<U", "doc": "scenario name"},
    "sequence": {"dtype": "int", "shape": [], "stored": "<i8", "doc": "sequence id"},
    "frame": {"dtype": "int", "shape": [], "stored": "<i8", "doc": "frame number in the sequence"},
    "head_box": {"dtype": "int32", "shape": [4], "stored": "<i4", "optional": True,
                 "doc": "x0, y0, x1, y1 (x1, y1 exclusive) of the mask, -1s if the mask is "
                        "empty; computed by the writer from the mask (if given it must match)"},
    "window": {"dtype": "int32", "shape": [4], "stored": "<i4", "optional": True,
               "doc": "windowed datasets only (manifest 'window'): x0, y0, x1, y1 (exclusive ends) of the "
                      "frame that this sample's images, depth, mask, classes, head_box and landmarks_2d "
                      "cover, in their pixels; stored top-left in arrays of the window capacity"},
    "meta": {"dtype": "dict", "shape": [], "stored": "<U", "optional": True,
             "doc": "JSON-able per-sample extras (exposure, gain, person position, room id...), "
                    "stored as JSON text with sorted keys; default {}"},
}
#: Fields the renderer must provide in every sample dict.
REQUIRED_FIELDS = tuple(k for k, v in SAMPLE_FIELDS.items() if not v.get("optional"))


def head_box_from_mask(mask: np.ndarray) -> np.ndarray:
    """Bounding box ``(x0, y0, x1, y1)`` (exclusive end) of a boolean mask, -1s if empty.

    Parameters
    ----------
    mask : (H, W) bool array

    Returns
    -------
    (4,) int32 array
    """
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return np.full(4, -1, dtype=np.int32)
    cols = np.flatnonzero(mask.any(axis=0))
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], dtype=np.int32)


#: Values of the class image (``classes``).
CLASS_BACKGROUND, CLASS_HEAD, CLASS_BODY, CLASS_UNLABELLED = 0, 1, 2, 255


def classes_from_mask(mask: np.ndarray) -> np.ndarray:
    """The class image that a head mask alone gives: head where the mask is, unlabelled elsewhere."""
    return np.where(mask, CLASS_HEAD, CLASS_UNLABELLED).astype(np.uint8)


def _classes(value, mask: np.ndarray, pos: int) -> np.ndarray:
    if value is None:
        return classes_from_mask(mask)
    classes = np.asarray(value)
    if classes.shape != mask.shape or classes.dtype.kind not in "ui":
        raise ValueError(f"sample {pos}: classes must be an integer array of shape {mask.shape}, "
                         f"got {classes.dtype} {classes.shape}")
    known = np.isin(classes, (CLASS_BACKGROUND, CLASS_HEAD, CLASS_BODY, CLASS_UNLABELLED))
    if not known.all():
        raise ValueError(f"sample {pos}: classes holds values other than 0, 1, 2 and 255")
    if not np.array_equal(classes == CLASS_HEAD, mask):
        raise ValueError(f"sample {pos}: classes == 1 must be exactly the head mask")
    return classes.astype(np.uint8)


def _pad(image: np.ndarray, height: int, width: int, fill) -> np.ndarray:
    """``image`` in the top-left corner of an array of ``height`` x ``width`` pixels filled with ``fill``."""
    if image.shape[:2] == (height, width):
        return image
    out = np.full((height, width, *image.shape[2:]), fill, dtype=image.dtype)
    out[: image.shape[0], : image.shape[1]] = image
    return out


def _sample_window(sample: dict, pos: int, height: int, width: int, windowed: bool) -> tuple[int, int]:
    """Height and width of a sample's images: its window's in a windowed dataset, else the frame's."""
    window = sample.get("window")
    if not windowed:
        if window is not None:
            raise ValueError(f"sample {pos} has a window, but the dataset holds full frames")
        return height, width
    if window is None:
        raise ValueError(f"sample {pos} has no window; a windowed dataset needs one per sample")
    x0, y0, x1, y1 = (int(v) for v in window)
    if not (0 < x1 - x0 <= width and 0 < y1 - y0 <= height):
        raise ValueError(f"sample {pos}: window {x0},{y0},{x1},{y1} does not fit the dataset's "
                         f"{width}x{height} window capacity")
    return y1 - y0, x1 - x0


def sample_columns(samples: list[dict], height: int, width: int, n_landmarks: int,
                    windowed: bool = False) -> dict[str, list]:
    """Validate the sample dicts and gather each field into a list (one entry per sample).

    ``height, width``: the stored image size (a windowed dataset's window capacity).
    """
    cols: dict[str, list] = {k: [] for k in SAMPLE_FIELDS}
    for pos, sample in enumerate(samples):
        missing = [k for k in REQUIRED_FIELDS if k not in sample]
        unknown = [k for k in sample if k not in SAMPLE_FIELDS]
        if missing or unknown:
            raise ValueError(f"sample {pos} of the shard: missing fields {missing}, unknown fields {unknown}")
        h, w = _sample_window(sample, pos, height, width, windowed)
        mask = as_array(sample["mask"], "mask", (h, w), "bool")
        box = head_box_from_mask(mask)
        if sample.get("head_box") is not None and not np.array_equal(np.asarray(sample["head_box"]), box):
            raise ValueError(f"sample {pos}: head_box {np.asarray(sample['head_box']).tolist()} does not "
                             f"match the mask's box {box.tolist()}")
        meta = sample.get("meta") or {}
        if not isinstance(meta, dict):
            raise TypeError(f"sample {pos}: meta must be a dict, got {type(meta).__name__}")
        cols["left"].append(_pad(as_array(sample["left"], "left", (h, w, 3), "u8"), height, width, 0))
        cols["right"].append(_pad(as_array(sample["right"], "right", (h, w, 3), "u8"), height, width, 0))
        cols["depth"].append(_pad(as_array(sample["depth"], "depth", (h, w), "float"), height, width, np.nan))
        cols["mask"].append(_pad(mask, height, width, False))
        cols["classes"].append(_pad(_classes(sample.get("classes"), mask, pos), height, width, CLASS_UNLABELLED))
        if windowed:
            cols["window"].append(np.asarray(sample["window"], np.int32))
        cols["pose"].append(as_array(sample["pose"], "pose", (3,), "float"))
        cols["landmarks_3d"].append(as_array(sample["landmarks_3d"], "landmarks_3d", (n_landmarks, 3), "float"))
        cols["landmarks_2d"].append(as_array(sample["landmarks_2d"], "landmarks_2d", (n_landmarks, 2), "float"))
        for key in ("identity", "sequence", "frame"):
            cols[key].append(as_int(sample[key], key))
        cols["lux"].append(as_float(sample["lux"], "lux"))
        for key in ("lighting", "scenario"):
            if not isinstance(sample[key], str):
                raise TypeError(f"sample field {key!r} must be a str, got {sample[key]!r}")
            cols[key].append(sample[key])
        cols["head_box"].append(box)
        cols["meta"].append(json.dumps(meta, sort_keys=True, separators=(",", ":"), default=json_default))
    return cols


def stack_columns(cols: dict[str, list]) -> dict[str, np.ndarray]:
    """Stack the per-sample columns into little-endian arrays (decoded form); no window column for full frames."""
    fields = {k: v for k, v in SAMPLE_FIELDS.items() if k != "window" or cols.get("window")}
    return storage.stack_columns(cols, fields)
