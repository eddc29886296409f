"""Does a model fit the camera it runs on? Its training camera and distance band against this one.

A pose network learns the patterns of the rig and the working distance its training
renders had: another baseline or field of view changes the depth channel's relief
and the detector's head sizes, and a head nearer than the matcher's search range is
never found at all. A model records both (:class:`TrainedCamera`, from the pattern
datasets it was trained on); the estimator compares them with its own rig and with
where it finds heads, and says once, in words a user can act on, what differs and
which command renders training data for this camera (:class:`CoverageMonitor`). It
also says when the rig's rectified rows stay apart: a calibration to do again.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from stereohead.distance import check_distance
from stereohead.rig import StereoRig

__all__ = ["TrainedCamera", "CoverageWarning", "CoverageMonitor", "camera_differences", "render_command",
           "fov_deg"]

#: Relative difference of a baseline or field of view that counts as another camera.
RIG_TOLERANCE = 0.10
#: Heads this much nearer or farther than the trained band (relative, then + 0.1 m) count as outside it.
BAND_SLACK = 0.15
#: Consecutive frames without a head, from the start, after which the monitor explains why.
FRAMES_WITHOUT_HEAD = 30
#: Heads found outside the band: this many, and this share of the heads found, before it is said
#: (one false box on a shelf behind the person is no reason).
OUTSIDE_FRAMES, OUTSIDE_SHARE = 5, 0.2
#: A calibration residual pooled over this many pairs that moves a pixel this far (px) is said:
#: the estimator undoes it, but the rig wants calibrating again.
RESIDUAL_FRAMES, RESIDUAL_WARN_PX = 10, 1.0


class CoverageWarning(UserWarning):
    """A model runs on a camera or at a distance its training data did not cover."""


def fov_deg(rig: StereoRig) -> tuple[float, float]:
    """Horizontal and vertical field of view of ``rig``, degrees."""
    return (math.degrees(2 * math.atan(rig.width / 2 / rig.fx)),
            math.degrees(2 * math.atan(rig.height / 2 / rig.fy)))


@dataclass(frozen=True)
class TrainedCamera:
    """The camera and working distance a model's training renders had, and the band it was validated for.

    Attributes
    ----------
    rig : StereoRig or None
        The training data's rig (None: unrecorded, or its datasets disagree).
    distance : (lo, hi) or None
        Camera-to-head band (m) the training renders covered, all datasets together.
    scenarios : tuple of str
    validated : (lo, hi) or None
        The band the estimator searches for this model when given none (``model.json``'s
        ``inference.distance``), where the model was measured to work beyond its training
        renders' band; None: the training band.
    """

    rig: StereoRig | None
    distance: tuple[float, float] | None
    scenarios: tuple[str, ...] = ()
    validated: tuple[float, float] | None = None

    @classmethod
    def from_metadata(cls, metadata: dict) -> "TrainedCamera":
        """Read it from a model's ``model.json`` (``training.data[*]``, ensemble members' too; ``inference``)."""
        data = _data_entries(metadata.get("training", {}) or {})
        rigs = [d.get("rig") for d in data]
        rig = StereoRig.from_dict(rigs[0]) if rigs and all(r is not None and r == rigs[0] for r in rigs) else None
        bands = [d.get("distance") for d in data]
        distance = None
        if bands and all(b is not None for b in bands):
            distance = (min(float(b[0]) for b in bands), max(float(b[1]) for b in bands))
        scenarios = tuple(sorted({s for d in data for s in d.get("scenario", [])}))
        validated = (metadata.get("inference", {}) or {}).get("distance")
        return cls(rig, distance, scenarios, None if validated is None else check_distance(validated))

    @property
    def band(self) -> tuple[float, float] | None:
        """The band the model covers: the validated one where recorded, else the training renders'."""
        return self.validated if self.validated is not None else self.distance

    def describe(self) -> str:
        """One phrase: the rig's size, baseline and field of view, and the band."""
        parts = []
        if self.rig is not None:
            h, _ = fov_deg(self.rig)
            parts.append(f"{self.rig.width}x{self.rig.height}, baseline {self.rig.baseline:.3f} m, "
                         f"horizontal field of view {h:.1f} deg")
        if self.distance is not None:
            parts.append(f"heads {self.distance[0]:g}-{self.distance[1]:g} m from the camera")
        if self.validated is not None:
            parts.append(f"validated for heads {self.validated[0]:g}-{self.validated[1]:g} m away")
        return "; ".join(parts) if parts else "an unrecorded camera"


def _data_entries(training: dict) -> list[dict]:
    found = [d for d in training.get("data", []) if isinstance(d, dict)]
    for member in training.get("members", []):
        found += _data_entries(member)
    return found


def camera_differences(trained: StereoRig, rig: StereoRig, tolerance: float = RIG_TOLERANCE) -> list[str]:
    """The figures in which ``rig`` differs from ``trained`` by more than ``tolerance``, one line each.

    Compared: the orientation, the baseline and both fields of view. The image size alone
    is no difference (patterns are resampled to 24 x 32 cells), only the optics are.
    """
    out = []
    if rig.orientation != trained.orientation:
        out.append(f"{rig.orientation} baseline against {trained.orientation} trained")
    if abs(rig.baseline - trained.baseline) > tolerance * trained.baseline:
        out.append(f"baseline {rig.baseline:.3f} m against {trained.baseline:.3f} m trained "
                   f"({100 * (rig.baseline / trained.baseline - 1):+.0f} %)")
    for name, now, then in zip(("horizontal", "vertical"), fov_deg(rig), fov_deg(trained)):
        if abs(now - then) > tolerance * then:
            out.append(f"{name} field of view {now:.1f} deg against {then:.1f} deg trained "
                       f"({100 * (now / then - 1):+.0f} %)")
    return out


def render_command(distance: tuple[float, float] | None, rig_path: str | None = None) -> str:
    """The command that renders training data for a camera (its rig file) and a band."""
    rig = f"--rig {rig_path}" if rig_path else "--rig RIG.json"
    if distance is None:
        return f"stereohead render {rig} --scenario desk --distance LO:HI --n 3000 --out data/my-camera"
    lo, hi = distance
    scenario = "desk" if hi <= 1.5 else "portrait"
    return f"stereohead render {rig} --scenario {scenario} --distance {lo:g}:{hi:g} --n 3000 --out data/my-camera"


class CoverageMonitor:
    """Watches an estimator's frames and warns once per kind when the model does not cover them.

    Parameters
    ----------
    trained : TrainedCamera
    rig : StereoRig
        The camera the estimator runs on.
    nearest_m, farthest_m : float
        Nearest depth the matcher's search range reaches and far end of the detector's
        working space, on ``rig``.
    search_px : int
        The matcher's search range, pixels.
    rig_path : str, optional
        The rig file, named in the suggested command.
    report : callable, optional
        Called with each message (default: ``warnings.warn(message, CoverageWarning)``).
    """

    def __init__(self, trained: TrainedCamera, rig: StereoRig, nearest_m: float, farthest_m: float,
                 search_px: int, rig_path: str | None = None, report=None):
        self.report = report
        self.trained, self.rig = trained, rig
        self.nearest_m, self.farthest_m, self.search_px = nearest_m, farthest_m, search_px
        self.rig_path = rig_path
        self.said: set[str] = set()
        self.frames = 0
        self.found = 0
        # heads found outside the trained band: how many, and the nearest and farthest of them
        self.outside, self.near, self.far = 0, math.inf, -math.inf

    def _say(self, kind: str, message: str) -> None:
        if kind not in self.said:
            self.said.add(kind)
            if self.report is not None:
                self.report(message)
            else:
                warnings.warn(message, CoverageWarning, stacklevel=3)

    def _advice(self, band: tuple[float, float] | None) -> str:
        return (f"render training data with `{render_command(band, self.rig_path)}`, "
                "then build patterns, train and validate (docs/cameras.md)")

    def check_rig(self) -> list[str]:
        """Warn (once) when the rig is not the trained one; returns the differences."""
        if self.trained.rig is None:
            return []
        diffs = camera_differences(self.trained.rig, self.rig)
        if diffs:
            self._say("rig", f"this model was trained for another camera ({self.trained.describe()}): "
                             f"{'; '.join(diffs)}. Its poses on this camera are not validated: "
                             + self._advice(self.trained.distance))
        return diffs

    def check_residual(self, residual) -> None:
        """Warn (once) when the rig's rectified rows stay far apart.

        ``residual``: the front end's pooled
        :class:`~stereohead.frontend.residual.CalibrationResidual` (None without ``align_rows``).
        """
        if residual is None or residual.frames < RESIDUAL_FRAMES or "residual" in self.said:
            return
        shift = residual.largest_shift_px((self.rig.width, self.rig.height))
        if shift >= RESIDUAL_WARN_PX:
            self._say("residual", f"the rectified views' rows are {residual.row_offset_px:+.1f} px apart at the "
                                  f"centre and turned {residual.rotation_deg:+.2f} deg (a pixel moved by up to "
                                  f"{shift:.1f} px), measured over {residual.frames} pairs: the estimator undoes "
                                  "it, but the rig's calibration has drifted or was poor. Calibrate again "
                                  "(`stereohead calibrate`, docs/cameras.md)")

    def update(self, found: bool, depth: float) -> None:
        """One frame: whether a head was found and its median depth (m)."""
        self.frames += 1
        band = self.trained.band
        if found:
            self.found += 1
            if band is None or "distance" in self.said or not math.isfinite(depth):
                return
            lo, hi = band[0] * (1 - BAND_SLACK) - 0.1, band[1] * (1 + BAND_SLACK) + 0.1
            if not lo <= depth <= hi:
                self.outside += 1
                self.near, self.far = min(self.near, depth), max(self.far, depth)
            if self.outside >= OUTSIDE_FRAMES and self.outside >= OUTSIDE_SHARE * self.found:
                near, far = self.near, self.far
                # heads that agree on a distance suggest its band; scattered ones are likelier
                # boxes on the room behind a person nearer than the search reaches
                suggested = (round(max(0.3, near - 0.15), 2), round(far + 0.25, 2)) if far <= 1.5 * near else None
                self._say("distance", f"{self.outside} of {self.found} heads were found outside the "
                                      f"band this model covers ({band[0]:g}-{band[1]:g} m from the "
                                      f"camera), at {near:.2f}-{far:.2f} m, so its poses there are not "
                                      f"validated. The matcher searches depths from {self.nearest_m:.2f} m: "
                                      "a person nearer is not seen, and boxes then lie on the room behind "
                                      "(give `--distance LO:HI`). For this camera and distance, "
                                      + self._advice(suggested))
        elif self.found == 0 and self.frames == FRAMES_WITHOUT_HEAD:
            trained = f"this model was trained for {self.trained.describe()}; " if band is not None else ""
            self._say("none", f"no head found in the first {self.frames} pairs. {trained}the matcher searches "
                              f"depths from {self.nearest_m:.2f} m ({self.search_px} px on this rig) and the "
                              f"detector up to {self.farthest_m:.1f} m. A nearer person needs `--distance LO:HI` "
                              "(metres, camera to head) to be searched for, and a model trained for it: "
                              + self._advice(None))
