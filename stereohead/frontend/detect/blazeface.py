"""Faces in an image by MediaPipe's BlazeFace (full-range model), run with onnxruntime (robot side).

BlazeFace is a small single-shot face detector that Google trained on photographs of
real faces and ships with MediaPipe (Apache License 2.0). Its full-range model looks
at the image letterboxed to 192x192 and scores one anchor per cell of a 48x48 grid;
each anchor regresses a box and six keypoints (the eyes, the nose tip, the mouth and
the two ear tragions). Where the disparity detector's cue of Viola-Jones faces misses
a bearded, turned or half-covered real face, BlazeFace still finds it.

The model file is :data:`BLAZEFACE_MODEL`, converted from MediaPipe's TFLite file
(``stereohead/pretrained/faces/README.md`` says how); onnxruntime, which runs the pose
networks, runs it too. The decoding follows MediaPipe's own: the SSD anchors of the
model's graph, a sigmoid score, and the weighted non-maximum suppression that averages
the overlapping boxes of one face by their scores.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

__all__ = ["BLAZEFACE_MODEL", "BlazeFace", "Face", "KEYPOINTS"]

#: The full-range BlazeFace model, ONNX (see the folder's README.md).
BLAZEFACE_MODEL = Path(__file__).resolve().parents[2] / "pretrained" / "faces" / "blazeface_full_range.onnx"
#: The model's square input, pixels, and its anchor grid (one anchor per cell, stride 4).
INPUT_PX = 192
GRID = 48
#: The keypoints' order, as MediaPipe names them (the subject's right eye is the image-left one).
KEYPOINTS = ("right_eye", "left_eye", "nose_tip", "mouth", "right_ear_tragion", "left_ear_tragion")
#: MediaPipe's settings for the full-range model: a face's least score, and the overlap (IoU)
#: above which two boxes are one face.
MIN_SCORE = 0.5
SAME_FACE_IOU = 0.3
# Raw scores are clipped before the sigmoid, as MediaPipe does.
_SCORE_CLIP = 80.0


@dataclass(frozen=True)
class Face:
    """One face BlazeFace found.

    Attributes
    ----------
    box : (4,) float
        ``x0, y0, x1, y1`` in image pixels (exclusive ends): about the brows to the chin,
        cheek to cheek.
    score : float
        The model's confidence, 0-1.
    keypoints : (6, 2) float
        Image pixels ``(x, y)`` of :data:`KEYPOINTS`.
    """

    box: np.ndarray
    score: float
    keypoints: np.ndarray


def _anchors() -> np.ndarray:
    """The anchors' centres (x, y), input pixels, rows of the grid first."""
    centres = (np.arange(GRID, dtype=np.float32) + 0.5) * np.float32(INPUT_PX / GRID)
    ys, xs = np.meshgrid(centres, centres, indexing="ij")
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


_ANCHORS = _anchors()


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    x0, y0 = np.maximum(box[0], boxes[:, 0]), np.maximum(box[1], boxes[:, 1])
    x1, y1 = np.minimum(box[2], boxes[:, 2]), np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1]) + (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    return inter / np.maximum(area - inter, 1e-12)


class BlazeFace:
    """The faces of an image, largest score first.

    Parameters
    ----------
    model : path, optional
        The ONNX file (default :data:`BLAZEFACE_MODEL`).
    threads : int
        onnxruntime intra-op threads.
    min_score : float
        Faces scored lower are dropped (default MediaPipe's).

    Notes
    -----
    Sessions are kept per file and thread count, as loading one takes longer than a frame.
    """

    _sessions: dict = {}

    def __init__(self, model: str | Path | None = None, threads: int = 1, min_score: float = MIN_SCORE):
        path = Path(BLAZEFACE_MODEL if model is None else model)
        if not (0.0 < min_score < 1.0):
            raise ValueError(f"min_score must lie in (0, 1), not {min_score!r}")
        if not path.is_file():
            raise FileNotFoundError(f"no BlazeFace model at {path}")
        key = (str(path), int(threads))
        if key not in BlazeFace._sessions:
            import onnxruntime

            options = onnxruntime.SessionOptions()
            options.intra_op_num_threads = int(threads)
            options.inter_op_num_threads = 1
            BlazeFace._sessions[key] = onnxruntime.InferenceSession(str(path), options,
                                                                    providers=["CPUExecutionProvider"])
        self._session = BlazeFace._sessions[key]
        self._input = self._session.get_inputs()[0].name
        self._min_logit = float(np.log(min_score / (1.0 - min_score)))

    def __call__(self, image: np.ndarray) -> list[Face]:
        """The faces in ``image`` ((H, W, 3) uint8 RGB, or (H, W) gray), highest score first."""
        image = np.asarray(image)
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"image must be (H, W, 3) or (H, W) uint8, not {image.shape} {image.dtype}")
        h, w = image.shape[:2]
        # letterboxed: the whole image, its aspect kept, centred on black
        scale = INPUT_PX / max(h, w)
        nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
        px, py = (INPUT_PX - nw) // 2, (INPUT_PX - nh) // 2
        canvas = np.zeros((INPUT_PX, INPUT_PX, 3), np.float32)
        canvas[py:py + nh, px:px + nw] = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)
        tensor = (canvas * np.float32(1.0 / 127.5) - np.float32(1.0)).transpose(2, 0, 1)[None]
        raw, logits = self._session.run(None, {self._input: np.ascontiguousarray(tensor)})
        raw, logits = raw[0], logits[0, :, 0]
        keep = logits > self._min_logit
        if not keep.any():
            return []
        score = 1.0 / (1.0 + np.exp(-np.clip(logits[keep], -_SCORE_CLIP, _SCORE_CLIP)))
        # box centre, box size and the keypoints, in input pixels from the anchor's centre; then the image's
        points = raw[keep].reshape(-1, 8, 2)
        origin, inverse = _ANCHORS[keep] - np.array([px, py], np.float32), np.float32(1.0 / scale)
        centre = (origin + points[:, 0]) * inverse
        half = points[:, 1] * (inverse / 2.0)
        keypoints = (origin[:, None] + points[:, 2:]) * inverse
        boxes = np.concatenate([centre - half, centre + half], axis=1)
        valid = (half > 0).all(axis=1)
        boxes, score, keypoints = boxes[valid], score[valid], keypoints[valid]
        faces = []
        remaining = np.argsort(-score, kind="stable")
        while remaining.size:
            # MediaPipe's weighted suppression: the boxes of one face averaged by their scores
            same = _iou(boxes[remaining[0]], boxes[remaining]) > SAME_FACE_IOU
            group = remaining[same]
            weights = score[group] / score[group].sum()
            faces.append(Face((boxes[group] * weights[:, None]).sum(axis=0).astype(np.float64),
                              float(score[remaining[0]]),
                              (keypoints[group] * weights[:, None, None]).sum(axis=0).astype(np.float64)))
            remaining = remaining[~same]
        return faces
