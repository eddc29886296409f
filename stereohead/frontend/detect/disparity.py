"""Head detection from the confidence-thresholded disparity alone (Jun, Park and Lee, section 2.3).

The confidence-thresholded disparity ("morphological feature", eq. 1) is
cleaned by a neighbourhood noise filter and a median filter and split into
masses at disparity jumps. The head is the top of a mass whose real-world
size, from the median head depth and the intercept theorem, fits the
head-size model, that stands in front of its surroundings and sits on a
body; of those, the nearest (the topmost among about equally near ones).
Stateless between frames. Robot side: never sees ground truth.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from stereohead.frontend.detect.band import DEFAULT_MAX_DEPTH_M, band_options, near_disparity, what_stands_in_front
from stereohead.frontend.detect.base import (
    HeadDetection,
    HeadSizeModel,
    check_band,
    check_inputs,
    clip_box,
    head_distance,
    in_band,
    median,
)
from stereohead.frontend.detect.candidate import (
    HeadCandidate,
    dense_extent,
    matched_region,
    plane_relief,
    trimmed_extent,
)
from stereohead.frontend.detect.face import DEFAULT_FACE_FINDER, FaceCue, face_detection
from stereohead.frontend.detect.masses import feature_disparity16, near_layers, split_masses, valid_mask
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

__all__ = ["HeadCandidate", "DisparityHeadDetector"]


class DisparityHeadDetector:
    """Head detection from the confidence-thresholded disparity alone (paper 2, section 2.3).

    Steps: feature map (eq. 1) -> neighbourhood noise filter -> median filter ->
    masses (connected feature pixels, cut where the disparity jumps) -> for each
    mass, the head hypothesis at its top (:class:`HeadCandidate`; if that fails,
    at the top of the mass's nearest layer, for masses that a smooth depth ramp
    such as the floor joins to things farther back): depth from the
    median disparity of the head band, width from the columns the mass fills in
    that band, height from the head-size model at that depth -> the tests of
    :meth:`plausible` -> of the plausible heads, those standing clearly in front
    of their surroundings (``clear_farther``) first; of those the nearest (the
    user in front hides the room), the topmost of those within ``depth_tier`` or
    ``reach`` of it (a hand or a knee held out in front of the head is nearer).

    Parameters
    ----------
    rig : StereoRig
        Calibration of the pair the disparity maps come from.
    confidence_threshold : float
        Matching confidence a disparity must exceed to be a feature pixel (eq. 1).
    near_confidence_threshold : float, optional
        The confidence that suffices nearer than
        :data:`~stereohead.frontend.detect.band.NEAR_DEPTH_M` (None: the same as
        ``confidence_threshold``); a near band's :meth:`band_options` set it.
    size_model : HeadSizeModel
        Real-world head box size.
    max_size_sigma : float
        Heads whose measured size lies further than this (Mahalanobis) from the
        size model, widened by ``pixel_error``, are rejected; that is, whose size
        log-likelihood is below the likelihood at this distance.
    pixel_error : float
        Uncertainty of the measured box edges, pixels (silhouettes are blurred by
        the matching window).
    neighbour_window : int
        Side of the square neighbourhood of the noise filter, pixels (odd).
    min_neighbours : float
        Share of that neighbourhood that must be feature pixels for a feature pixel to stay.
    jump : float
        Relative disparity step within ``jump_window`` that separates two masses
        (a head from the shelf behind it).
    jump_window : int
        Side of the square window over which the step is measured, pixels (odd).
    min_fill : float
        Share of the head box the mass must cover.
    margin : float
        Relative disparity by which a surrounding feature must be smaller than
        the head's to count as farther (0.08: 0.16 m behind a head at 2 m).
    min_farther : float
        Share of the surrounding features that must be farther than the head.
    min_surround : int
        Surrounding features needed to tell whether the head stands in front of
        them; with fewer (a texture-less wall) the test cannot object.
    min_body : float
        Share of the region below the box that must hold disparities no more than
        ``body_depth`` behind the head (neck, shoulders).
    body_depth : float
        How far behind the head's median depth the neck and shoulders may be, metres.
    min_crown : float
        Width of the top quarter of the head over the head's width at least; a
        small blob on a wide body is not a head.
    height_factor : float
        Box height as a multiple of the model's mean head height at the head depth
        (disparity cannot tell the chin from the neck).
    depth_tier : float
        Of the plausible heads, those within this relative depth of the nearest
        compete, and the topmost wins.
    reach : float
        ...or within this many metres behind the nearest, if that is more: a hand,
        an arm or a knee a person holds out in front of the head (seated, a phone, a
        gesture) is nearer than the head by up to about this much.
    clear_farther : float
        Plausible heads with at least this share of farther surroundings (or too
        few to measure) are preferred to the other plausible ones, whatever their
        depth: a patch of a side wall passes ``min_farther`` more easily than this.
    max_cut_crown : float
        A box that reaches the image's bottom has no shoulders in view to test; its crown
        must then be narrower than this share of its width (a head's top is round).
    max_depth : float
        Far end of the working space, metres: farther masses are not looked at
        (at 5 m a 9 cm baseline gives about 5 px of disparity).
    min_relief : float
        Depth relief (metres, see :attr:`HeadCandidate.relief`) a near head must have; a flat
        thing of head size (a board or tablet held up, a monitor) has none. Tested only where
        that relief spans at least ``relief_steps`` disparity pixels.
    relief_steps : float
        Disparity pixels that ``min_relief`` must span at a head's depth to be measured.
    face_cue : bool
        Where no disparity mass holds a plausible head, take the nearest face that a face
        detector finds at a plausible depth (:class:`~stereohead.frontend.detect.face.FaceCue`):
        a real face's smooth skin can leave the disparity with little more than its outline.
    face_finder : str
        That face detector (:data:`~stereohead.frontend.detect.face.FACE_FINDERS`; default
        BlazeFace, and OpenCV's cascade where it gives no head).
    face_first : bool
        Ask the face cue's first finder (BlazeFace) on every frame, before the masses: a face
        wholly in view at a plausible depth gives the head, the masses only where none does.
    face_unmeasured : bool
        The face cue's BlazeFace faces whose head the disparity cannot measure give the head box
        the face implies (:class:`~stereohead.frontend.detect.face.FaceCue`'s ``unmeasured``;
        default); False: no head.
    face_check : bool
        Where the masses give a head, ask the face cue's first finder (BlazeFace) too: a face wholly
        in view at a plausible depth whose centre lies outside the mass head's box gives the head
        instead (a chair back, a desk's edge or a board the masses took for it). A face inside the
        box leaves the mass's head, and where no face is found it stands. Acts only with the face cue.
    band : (lo, hi), optional
        Camera-to-head band the user gave, metres: a head whose distance along its ray lies
        outside it (:func:`~stereohead.frontend.detect.base.in_band`) is never returned, however
        plausible; a person farther back, the room, or a board held nearer than the band.
        None: any depth up to ``max_depth``.
    column_share : float
        The head's width is the run of columns of the head band in which the mass
        has at least this share of the pixels of its densest column (0: all its
        columns, 1 % strays trimmed on each side); a line of matching noise or an
        edge of the room joined to the head at its depth does not widen it.
    """

    name = "disparity"
    #: Stateless and working on disparity alone, so a window of a frame is searched by a detector
    #: for the window's rig (:meth:`StereoRig.cropped <stereohead.rig.StereoRig.cropped>`):
    #: what :class:`~stereohead.frontend.pipeline.FrontEnd`'s tracking does.
    searches_windows = True

    def __init__(self, rig: StereoRig, *, confidence_threshold: float = 0.5,
                 near_confidence_threshold: float | None = None,
                 size_model: HeadSizeModel = HeadSizeModel(), max_size_sigma: float = 3.0,
                 pixel_error: float = 2.0, neighbour_window: int = 5, min_neighbours: float = 0.4,
                 jump: float = 0.08, min_fill: float = 0.35, margin: float = 0.08, min_farther: float = 0.5,
                 min_surround: int = 20, min_body: float = 0.15, height_factor: float = 1.0,
                 jump_window: int = 7, depth_tier: float = 0.1, max_depth: float = DEFAULT_MAX_DEPTH_M,
                 min_crown: float = 0.5, body_depth: float = 0.25, column_share: float = 0.2,
                 clear_farther: float = 0.9, reach: float = 0.6, max_cut_crown: float = 0.95,
                 min_relief: float = 0.04, relief_steps: float = 1.0, face_cue: bool = True,
                 face_finder: str = DEFAULT_FACE_FINDER, face_first: bool = False, face_unmeasured: bool = True,
                 face_check: bool = True, band: tuple[float, float] | None = None):
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
        if not isinstance(size_model, HeadSizeModel):
            raise ValueError(f"size_model must be a HeadSizeModel, not {type(size_model).__name__}")
        for name, value in (("confidence_threshold", confidence_threshold), ("min_neighbours", min_neighbours),
                            ("min_fill", min_fill), ("min_body", min_body), ("min_farther", min_farther),
                            ("margin", margin), ("jump", jump), ("min_crown", min_crown),
                            ("column_share", column_share), ("clear_farther", clear_farther),
                            ("max_cut_crown", max_cut_crown)):
            if not (0.0 <= value <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], not {value!r}")
        for name, value in (("min_relief", min_relief), ("relief_steps", relief_steps)):
            if not (value >= 0):
                raise ValueError(f"{name} must be >= 0, not {value!r}")
        self.min_relief, self.relief_steps = float(min_relief), float(relief_steps)
        self.face_cue = (FaceCue(rig, face_finder, max_depth=max_depth, unmeasured=face_unmeasured)
                         if face_cue else None)
        if face_first and self.face_cue is None:
            raise ValueError("face_first needs the face cue (face_cue=True)")
        self.face_first = bool(face_first)
        self.face_check = bool(face_check) and self.face_cue is not None
        for name, value in (("max_size_sigma", max_size_sigma), ("height_factor", height_factor),
                            ("max_depth", max_depth), ("body_depth", body_depth)):
            if not (value > 0):
                raise ValueError(f"{name} must be positive, not {value!r}")
        for name, value in (("pixel_error", pixel_error), ("depth_tier", depth_tier), ("reach", reach),
                            ("min_surround", min_surround)):
            if not (value >= 0):
                raise ValueError(f"{name} must be >= 0, not {value!r}")
        for name, value, smallest in (("neighbour_window", neighbour_window, 1), ("jump_window", jump_window, 3)):
            if not isinstance(value, (int, np.integer)) or value < smallest or value % 2 == 0:
                raise ValueError(f"{name} must be an odd number of pixels >= {smallest}, not {value!r}")
        self.rig = rig
        self.confidence_threshold = float(confidence_threshold)
        self.near_confidence_threshold = None
        if near_confidence_threshold is not None:
            if not (0.0 <= near_confidence_threshold <= 1.0):
                raise ValueError(f"near_confidence_threshold must lie in [0, 1], not {near_confidence_threshold!r}")
            self.near_confidence_threshold = float(near_confidence_threshold)
        self.size_model = size_model
        self.max_size_sigma = float(max_size_sigma)
        self.pixel_error = float(pixel_error)
        self.neighbour_window = int(neighbour_window)
        self.min_neighbours = float(min_neighbours)
        self.jump = float(jump)
        self.jump_window = int(jump_window)
        self.min_fill = float(min_fill)
        self.margin = float(margin)
        self.min_farther = float(min_farther)
        self.min_surround = int(min_surround)
        self.min_body = float(min_body)
        self.min_crown = float(min_crown)
        self.body_depth = float(body_depth)
        self.column_share = float(column_share)
        self.clear_farther = float(clear_farther)
        self.height_factor = float(height_factor)
        self.depth_tier = float(depth_tier)
        self.reach = float(reach)
        self.max_cut_crown = float(max_cut_crown)
        self.max_depth = float(max_depth)
        self.band = check_band(band)
        # Masses smaller than a third of the box of the smallest head at the far end of the
        # working space cannot hold one.
        w_far, h_far = size_model.expected_pixels(max_depth, rig)
        self.min_mass = max(8, int(w_far * h_far * min_fill / 3))

    #: Constructor options for heads ``distance = (lo, hi)`` m from the camera (:func:`.band.band_options`).
    band_options = staticmethod(band_options)

    def reset(self) -> None:
        """Nothing to forget: the method keeps no state between frames."""

    def feature_disparity(self, dmap: DisparityMap) -> np.ndarray:
        """Median-filtered constrained disparity after the noise filter, float32 pixels; 0: no feature.

        Feature pixels (eq. 1) of which fewer than ``min_neighbours`` of the
        ``neighbour_window`` neighbourhood are features are noise and dropped.
        Values are quantised to the matcher's 1/16 px.
        """
        return self._feature_disparity16(dmap).astype(np.float32) * np.float32(1.0 / 16.0)

    def _feature_disparity16(self, dmap: DisparityMap, valid: np.ndarray | None = None) -> np.ndarray:
        """:meth:`feature_disparity` in uint16 units of 1/16 px (:func:`.masses.feature_disparity16`)."""
        near = None
        if self.near_confidence_threshold is not None:
            near = (self.near_confidence_threshold, near_disparity(self.rig))
        return feature_disparity16(dmap, self.confidence_threshold, self.neighbour_window, self.min_neighbours, valid,
                                   near)

    def masses(self, disparity: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """Connected feature masses, split where the disparity jumps: ``(count, labels, stats)``.

        ``disparity`` is :meth:`feature_disparity` (float32 px) or its uint16 1/16 px form
        (:func:`~stereohead.frontend.detect.masses.split_masses` with this detector's ``jump``).
        """
        return split_masses(disparity, self.jump, self.jump_window)

    def _worth_a_look(self, n: int, labels: np.ndarray, stats: np.ndarray,
                      disparity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Labels of the masses big enough, at their rough depth, to hold the smallest plausible head.

        Returned with their rough (mean) disparities.

        The rough depth is the mean disparity on a coarse pixel grid: cheap, and
        only used to skip masses that are clearly too small.
        """
        grid_labels = labels[::4, ::4].ravel()
        grid_d = disparity[::4, ::4].ravel()
        sums = np.bincount(grid_labels, weights=grid_d, minlength=n)
        counts = np.bincount(grid_labels, minlength=n)
        mean_d = np.divide(sums, counts, out=np.zeros(n), where=counts > 0)
        # A mass that the floor joins to the far walls can average beyond the working space
        # while the person standing on it is well inside: the depth test takes the mass's
        # nearest part.
        near_d = np.zeros(n)
        # per-label maximum by one sort and a reduction (np.maximum.at is several times slower)
        # (labels as uint16 where they fit: numpy sorts those stably by radix, far faster)
        keys = grid_labels.astype(np.uint16) if n <= np.iinfo(np.uint16).max + 1 else grid_labels
        order = np.argsort(keys, kind="stable")
        sorted_labels = grid_labels[order]
        starts = np.flatnonzero(np.r_[True, sorted_labels[1:] != sorted_labels[:-1]])
        near_d[sorted_labels[starts]] = np.maximum.reduceat(grid_d[order], starts)
        rig, model, sig = self.rig, self.size_model, self.max_size_sigma
        # Head size (pixels) per pixel of disparity: f * size / z = f * size * d / (f_d * b).
        per_d = 1.0 / (rig.disparity_focal * rig.baseline)
        min_w = rig.fx * max(model.width_mean - sig * model.width_std, 0.02) * per_d * mean_d
        min_h = rig.fy * max(model.height_mean - sig * model.height_std, 0.02) * per_d * mean_d
        min_d = rig.disparity_focal * rig.baseline / self.max_depth
        # 80 % of the smallest head: the rough depth may be that of a nearer body.
        ok = ((near_d >= min_d) & (stats[:, cv2.CC_STAT_WIDTH] >= 0.8 * min_w)
              & (stats[:, cv2.CC_STAT_HEIGHT] >= 0.8 * min_h)
              & (stats[:, cv2.CC_STAT_AREA] >= np.maximum(self.min_mass, 0.64 * self.min_fill * min_w * min_h)))
        ok[0] = False
        labels_ok = np.flatnonzero(ok)
        return labels_ok, mean_d[labels_ok]

    def candidate(self, labels: np.ndarray, stats: np.ndarray, disparity: np.ndarray, label: int,
                  region: tuple[int, int, int, int] | None = None,
                  beyond: float = math.inf, matched: np.ndarray | None = None) -> HeadCandidate | None:
        """The head hypothesis at the top of mass ``label``; None if the mass has no usable top.

        ``region`` (x0, y0, x1, y1, exclusive) is where the matcher could find
        disparities at all (default: the whole map); a box touching its left,
        top or right edge is marked ``cut``. Masses whose top is clearly farther
        than ``beyond`` metres are skipped (None). ``matched`` is the matcher's own
        disparity (NaN: none), in which the body below a head is looked for (default:
        ``disparity``).
        """
        rig, model = self.rig, self.size_model
        x, y, w, h, _ = (int(v) for v in stats[label])
        # Only the top of the mass matters: look at rows down to twice the tallest head
        # at the depth of the mass's top row.
        top = disparity[y, x:x + w][labels[y, x:x + w] == label]
        z_top = rig.disparity_to_depth(float(top.max())) if top.size else math.nan
        # A face can be ~15 cm nearer than the top of its head.
        if not math.isfinite(z_top) or z_top - 0.15 > beyond:
            return None
        sig = self.max_size_sigma
        tallest = rig.fy * (model.height_mean + sig * model.height_std) / z_top
        # The top row is the nearest part of the head at most ~15 cm in front of its median.
        shortest = rig.fy * (model.height_mean - sig * model.height_std) / (z_top + 0.15)
        narrowest = rig.fx * (model.width_mean - sig * model.width_std) / (z_top + 0.15)
        if h < shortest or w < narrowest:
            return None
        h = min(h, math.ceil(2.0 * tallest))
        sub = labels[y:y + h, x:x + w] == label
        rows, cols = np.nonzero(sub)  # row-major: the first pixels are the top of the mass
        values = disparity[y:y + h, x:x + w][sub]  # the same order, without the gather by index
        # Depth from the top of the mass first, then from the head band that depth implies.
        z = rig.disparity_to_depth(median(values[: max(16, len(values) // 8)]))
        if not math.isfinite(z):
            return None
        _, h_px = model.expected_pixels(z, rig)
        z = rig.disparity_to_depth(median(values[: np.searchsorted(rows, 0.8 * h_px)]))
        if not math.isfinite(z):
            return None
        _, h_px = model.expected_pixels(z, rig)
        n_upper = int(np.searchsorted(rows, 0.7 * h_px))
        if n_upper < 8:
            return None
        # The upper head, above the shoulders.
        if self.column_share > 0:
            w_px, _ = model.expected_pixels(z, rig)
            x0, x1 = dense_extent(cols[:n_upper], w, self.column_share, max(1, round(0.15 * w_px)))
        else:
            x0, x1 = trimmed_extent(cols[:n_upper], w)
        # The crown (top quarter of a head) is nearly as wide as the head; a small blob on
        # a wide body, whose band takes in the shoulders, is not.
        n_crown = int(np.searchsorted(rows, h_px / 4.0))
        in_head = (cols[:n_crown] >= x0) & (cols[:n_crown] < x1)
        c0, c1 = trimmed_extent(cols[:n_crown][in_head], w)
        crown = (c1 - c0) / max(x1 - x0, 1.0)
        x0, x1 = x + x0, x + x1
        y1 = y + min(self.height_factor * h_px, float(stats[label, cv2.CC_STAT_HEIGHT]))
        measured = model.with_pixel_error(z, rig, self.pixel_error)
        width_m, height_m = (x1 - x0) * z / rig.fx, (y1 - y) * z / rig.fy
        log_likelihood = measured.log_likelihood(width_m, height_m)
        size_sigma = measured.distance(width_m, height_m)
        box = clip_box(x0, y, x1, y1, rig.width, rig.height)
        # The rows are sorted: those above the box's bottom are a prefix, and only its columns are tested.
        n_box = int(np.searchsorted(rows, box[3] - y))
        box_cols = cols[:n_box]
        inside = (box_cols >= box[0] - x) & (box_cols < box[2] - x)
        area = max(1, int((box[2] - box[0]) * (box[3] - box[1])))
        fill = float(np.count_nonzero(inside)) / area
        pixels = np.stack([y + rows[:n_box][inside], x + box_cols[inside]], axis=1)
        rx0, ry0, rx1, _ = region if region is not None else (0, 0, labels.shape[1], labels.shape[0])
        cut = bool(box[0] <= rx0 or box[1] <= ry0 or box[2] >= rx1)
        if size_sigma > self.max_size_sigma or fill < self.min_fill or crown < self.min_crown:
            # Already implausible: the costlier surroundings are not measured.
            return HeadCandidate(box, z, log_likelihood, size_sigma, fill, crown, math.nan, math.nan, cut, pixels)
        head_disparity = rig.disparity_focal * rig.baseline / z
        relief = self._relief(pixels, disparity, head_disparity, z)
        farther = self._farther_share(labels, disparity, box, label, head_disparity)
        body = self._body_share(disparity if matched is None else matched, box, z)
        if math.isnan(body) and crown > self.max_cut_crown:
            # No shoulders to see: then the top must be round, as a head's is, not flat like a
            # torso's or a box's.
            body = 0.0
        return HeadCandidate(box, z, log_likelihood, size_sigma, fill, crown, farther, body, cut, pixels, relief)

    def _relief(self, pixels: np.ndarray, disparity: np.ndarray, head_disparity: float, depth: float) -> float:
        """:func:`~stereohead.frontend.detect.candidate.plane_relief` where it can be told; NaN elsewhere."""
        if self.min_relief <= 0 or head_disparity * self.min_relief / depth < self.relief_steps or len(pixels) < 30:
            return math.nan
        return plane_relief(pixels, disparity, head_disparity, depth)

    def _farther_share(self, labels: np.ndarray, disparity: np.ndarray, box: np.ndarray, label: int,
                       head_disparity: float) -> float:
        """Share of the features left of, right of and above the box, not nearer than it, that lie farther.

        A head stands in front of its background; the top of a wall, shelf or
        floor patch does not. Features nearer than the head are left out: they hide the background.
        """
        x0, y0, x1, y1 = (int(v) for v in box)
        w, h = x1 - x0, y1 - y0
        # The lower part of the box's sides is left out: shoulders are not background.
        ox0, oy0 = max(0, x0 - w // 2), max(0, y0 - h // 3)
        ox1, oy1 = min(labels.shape[1], x1 + w // 2), y0 + (3 * h) // 5
        around_d = disparity[oy0:oy1, ox0:ox1]
        # Something nearer than the head beside it (a board or a hand held up, a door frame) hides
        # the background there, and tells nothing of whether the head stands in front of it.
        around = ((around_d > 0) & (around_d <= head_disparity * (1.0 + self.margin))
                  & (labels[oy0:oy1, ox0:ox1] != label))
        around[y0 - oy0:, x0 - ox0:x1 - ox0] = False
        count = int(around.sum())
        if count < max(1, self.min_surround):
            return math.nan
        return float((around_d[around] < head_disparity * (1.0 - self.margin)).sum() / count)

    def _body_share(self, disparity: np.ndarray, box: np.ndarray, head_depth: float) -> float:
        """Share of the region below the box (half a box high) with features at most ``body_depth`` behind the head.

        A head sits on a neck and shoulders; a speck of matching noise on the
        ceiling or a picture frame does not. The matcher's disparity counts, not only
        the confident features: a plain shirt seen close up has little texture, yet
        the matcher carries its depth across it. NaN (cannot tell) when the box ends
        within an eighth of its height of the image's bottom: a head close to the
        camera leaves its shoulders out of the frame.
        """
        x0, y0, x1, y1 = (int(v) for v in box)
        w, h = x1 - x0, y1 - y0
        bx0, bx1 = max(0, x0 - w // 4), min(disparity.shape[1], x1 + w // 4)
        by1 = min(disparity.shape[0], y1 + h // 2)
        if by1 - y1 < max(2, h // 8) and y1 + h // 2 > disparity.shape[0]:
            return math.nan
        if by1 <= y1 or bx1 <= bx0:
            return 0.0
        below = disparity[y1:by1, bx0:bx1]
        rig = self.rig
        limit = rig.disparity_focal * rig.baseline / (head_depth + self.body_depth)
        with np.errstate(invalid="ignore"):
            return float((below >= limit).mean())

    def plausible(self, c: HeadCandidate) -> bool:
        """Whether ``c`` passes the tests a head must pass.

        Whole, in the working space and the band, of head size, round where its relief can be told, filled,
        in front of its surroundings, on a body.
        """
        return (not c.cut and c.depth <= self.max_depth
                and in_band(head_distance(c.depth, c.box, self.rig), self.band)
                and c.size_sigma <= self.max_size_sigma
                and c.fill >= self.min_fill and c.crown >= self.min_crown and not (c.relief < self.min_relief)
                and not (c.farther < self.min_farther) and not (c.body < self.min_body))

    def _clear(self, c: HeadCandidate) -> bool:
        """Whether a head stands clearly in front of its surroundings (or they cannot be measured)."""
        return not (c.farther < self.clear_farther)

    def candidates(self, dmap: DisparityMap) -> list[HeadCandidate]:
        """Head hypotheses of all masses large enough to hold one, top of the image first."""
        return list(self._scan(dmap, prune=False))

    def _scan(self, dmap: DisparityMap, prune: bool):
        """Yield head hypotheses; with ``prune``, only those that can still win.

        Pruned, the masses go nearest first and, once a plausible head that stands
        clearly in front of its surroundings is found, masses whose top lies
        beyond the depth tier of the nearest such head so far are skipped: they
        cannot be chosen.
        """
        valid = valid_mask(dmap)
        disparity16 = self._feature_disparity16(dmap, valid)
        n, labels, stats = self.masses(disparity16)
        disparity = np.multiply(disparity16, np.float32(1.0 / 16.0), dtype=np.float32)  # in one pass
        big, rough = self._worth_a_look(n, labels, stats, disparity)
        if prune:
            big = big[np.argsort(-rough, kind="stable")]
        else:
            # Scan from the top of the image down, as the paper scans the feature map.
            big = big[np.argsort(stats[big, cv2.CC_STAT_TOP], kind="stable")]
        region = matched_region(valid)
        limit = math.inf
        for label in big:
            c = self.candidate(labels, stats, disparity, int(label), region, beyond=limit, matched=dmap.disparity)
            found = []
            if c is not None and not self.plausible(c):
                # A mass can join things at very different depths over a smooth ramp: a seated
                # person, the chair, the floor and, along it, the shelf behind, whose top is then
                # the mass's top; and a whole person's knees or hands stand nearer than the head.
                # The head is the top of one of the mass's near layers: the nearest, or the
                # nearest two or three together (knees, then the torso and head behind them).
                for new_label, stats in self._near_layers(labels, stats, disparity, int(label)):
                    layer_c = self.candidate(labels, stats, disparity, new_label, region, beyond=limit,
                                             matched=dmap.disparity)
                    if layer_c is not None:
                        found.append(layer_c)
                        if self.plausible(layer_c):
                            break
            found = found or ([c] if c is not None else [])
            for c in found:
                if prune and self.plausible(c) and self._clear(c):
                    limit = min(limit, self._tier(c.depth))
                yield c

    def _competes(self, c: HeadCandidate, nearest: HeadCandidate) -> bool:
        """Whether ``c`` competes with the nearest plausible head for being the head.

        Within ``reach`` (or ``depth_tier``) behind it and above or below it (its centre within
        one and a half box widths sideways): a hand or a knee held out in front of a head stands
        in its columns. Something about as near but beside it (a cupboard's top across the room
        from a standing person, a wall corner just behind a near head) is another thing, and the
        nearest stays the head.
        """
        if c.depth > self._tier(nearest.depth):
            return False
        width = max(c.box[2] - c.box[0], nearest.box[2] - nearest.box[0])
        return abs((c.box[0] + c.box[2]) - (nearest.box[0] + nearest.box[2])) / 2 <= 1.5 * width

    def _tier(self, depth: float) -> float:
        """Farthest depth that competes with a plausible head at ``depth`` (see ``depth_tier`` and ``reach``)."""
        return depth + max(depth * self.depth_tier, self.reach)

    def _near_layers(self, labels: np.ndarray, stats: np.ndarray, disparity: np.ndarray,
                     label: int, count: int = 3):
        """Mass ``label``'s nearest layers as new labels (:func:`~stereohead.frontend.detect.masses.near_layers`)."""
        yield from near_layers(labels, stats, disparity, label, self.jump, self.min_mass, count)

    def _from_face(self, left: np.ndarray, dmap: DisparityMap, finders: tuple[str, ...] | None = None) -> HeadDetection:
        """The head of the nearest plausible face wholly in view (``face_cue``; only ``finders``'s), or "no head"."""
        faces = self.face_cue.faces(left, dmap, self.band, finders) if self.face_cue is not None else []
        if not faces:
            return HeadDetection.none(self.name)
        return face_detection(faces[0], dmap, self.rig, self.jump, self.name)

    def _face_elsewhere(self, left: np.ndarray, dmap: DisparityMap, box: np.ndarray) -> HeadDetection | None:
        """The head of the nearest face of the first finder whose centre lies outside ``box`` (``face_check``), or None.

        Only the nearest face is looked at: where it lies inside the mass's box, both say the same head.
        """
        faces = self.face_cue.faces(left, dmap, self.band, self.face_cue.finders[:1])
        if not faces:
            return None
        fx0, fy0, fx1, fy1 = (float(v) for v in faces[0].face)
        cx, cy = 0.5 * (fx0 + fx1), 0.5 * (fy0 + fy1)
        x0, y0, x1, y1 = (float(v) for v in box)
        if x0 <= cx < x1 and y0 <= cy < y1:
            return None
        return face_detection(faces[0], dmap, self.rig, self.jump, self.name)

    def detect(self, left_rgb: np.ndarray, dmap: DisparityMap) -> HeadDetection:
        """Find the head in one frame.

        Parameters
        ----------
        left_rgb : (H, W, 3) or (H, W) uint8
            Left image (for the face cue; the masses work on the disparity).
        dmap : DisparityMap
            Disparity of the pair in the left image, the rig's size.

        Returns
        -------
        HeadDetection
            ``found=False`` when no mass has a plausible head on top.
        """
        check_inputs(left_rgb, dmap, self.rig, need_colour=False)
        if self.face_first:
            first = self._from_face(left_rgb, dmap, self.face_cue.finders[:1])
            if first.found:
                return first
        heads = [c for c in self._scan(dmap, prune=True) if self.plausible(c)]
        if not heads:
            return self._from_face(left_rgb, dmap)
        # A head stands clearly in front of the room; a patch of a side wall or of matching
        # noise that passes the tests is at best half in front (the wall goes on nearer on
        # one side). Those come second.
        heads = [c for c in heads if self._clear(c)] or heads
        # The person in front occludes the rest of the room, so the nearest plausible head
        # is the user's; among heads about as near, or nearer than it by no more than a hand
        # or a knee reaches forward, the topmost (the paper's scan from the top), which is
        # the head rather than a shoulder, a hand or a knee of the same person.
        first = min(heads, key=lambda c: c.depth)
        best = min((c for c in heads if self._competes(c, first)), key=lambda c: c.box[1])
        in_front = what_stands_in_front(left_rgb, dmap, float(best.depth), self.band, self.rig, self.size_model,
                                        self.face_cue, self.jump, self.name)
        if in_front is not None:  # the person in front hides the room: their face, or no head
            return in_front
        if self.face_check:
            elsewhere = self._face_elsewhere(left_rgb, dmap, best.box)
            if elsewhere is not None:
                return elsewhere
        mask = np.zeros(dmap.disparity.shape, bool)
        mask[best.pixels[:, 0], best.pixels[:, 1]] = True
        return HeadDetection(True, best.box, mask, float(best.depth), float(best.log_likelihood), self.name)
