"""How much of the head's angle off the optical axis a model reports into its pose, fitted on renders.

A crop shows the head as seen along the ray through it, while a pose label is against the
camera's axes: a head well right of the axis that faces the camera has a pan as large as its
azimuth, and a frontal-looking crop. Nets trained on such crops learn the difference only in
part. Over the heads the full estimator finds, least squares give

* ``pan_est = a * pan + b * azimuth + c`` and
* ``tilt_est = a * tilt + b * elevation + c``,

the angles those of the found box's centre (:func:`~stereohead.frontend.aim.box_ray_angles`).
``b`` is the share of the ray's angle the nets report: 0 for a pose that keeps its scale
wherever the head is, 1 for a pose against the ray. :func:`measure_ray_share` fits both on
rendered datasets with the model's nets alone (no share taken off); a model that records
them (:meth:`PoseModel.with_inference(ray_share=...) <stereohead.model.loading.PoseModel.with_inference>`)
has them taken off by the estimator. Fit on renders that spread heads across the image
(robot scenes), of people the model did not train on and that will not test it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from stereohead.errors import UserError
from stereohead.eval.frames import IOU_FOUND, FrameRecords, run_estimator_on
from stereohead.model.folder import MAX_RAY_SHARE

__all__ = ["AngleFit", "RayShare", "fit_angle", "fit_ray_share", "measure_ray_share", "MIN_HEADS",
           "MIN_AZIMUTH_SPREAD_DEG"]

#: Fewest heads found, and the least spread of their azimuths (standard deviation, deg), that a
#: share is fitted on: heads near the axis cannot tell the share from noise.
MIN_HEADS = 30
MIN_AZIMUTH_SPREAD_DEG = 5.0


@dataclass(frozen=True)
class AngleFit:
    """``estimated = a * true + b * angle + c`` over ``n`` heads (degrees), with ``b``'s standard error."""

    a: float
    b: float
    c: float
    b_error: float
    rms: float
    n: int
    spread: float  # standard deviation of the ray's angle over the heads, deg

    def to_dict(self) -> dict:
        """The fit as plain JSON-ready values."""
        return asdict(self)


@dataclass(frozen=True)
class RayShare:
    """The pan fit on azimuth and the tilt fit on elevation of one model."""

    pan: AngleFit
    tilt: AngleFit

    @property
    def shares(self) -> tuple[float, float]:
        """``(b_pan, b_tilt)``: what ``ray_share`` records."""
        return self.pan.b, self.tilt.b

    def to_dict(self) -> dict:
        """Both fits as plain JSON-ready values."""
        return {"pan": self.pan.to_dict(), "tilt": self.tilt.to_dict()}


def fit_angle(estimated: np.ndarray, true: np.ndarray, angle: np.ndarray) -> AngleFit:
    """Least squares ``estimated = a * true + b * angle + c``; needs at least 4 rows."""
    estimated, true, angle = (np.asarray(v, np.float64).ravel() for v in (estimated, true, angle))
    if len(true) < 4:
        raise UserError(f"a fit of the ray's share needs at least 4 heads, got {len(true)}")
    design = np.stack([true, angle, np.ones_like(true)], axis=1)
    coef, *_ = np.linalg.lstsq(design, estimated, rcond=None)
    residual = estimated - design @ coef
    dof = max(len(true) - 3, 1)
    covariance = np.linalg.pinv(design.T @ design) * float(residual @ residual) / dof
    return AngleFit(a=float(coef[0]), b=float(coef[1]), c=float(coef[2]), b_error=float(np.sqrt(covariance[1, 1])),
                    rms=float(np.sqrt(np.mean(residual ** 2))), n=int(len(true)), spread=float(np.std(angle)))


def fit_ray_share(records: FrameRecords) -> RayShare:
    """Both fits over the frames of ``records`` whose head was found (IoU >= :data:`IOU_FOUND`).

    The estimates are the frames' own (``raw``: no filter); the angles the found box's.
    """
    pick = records.found & (records.iou >= IOU_FOUND) & np.isfinite(records.raw[:, :2]).all(axis=1)
    raw, truth, ray = records.raw[pick], records.truth[pick], records.ray[pick]
    return RayShare(pan=fit_angle(raw[:, 0], truth[:, 0], ray[:, 0]),
                    tilt=fit_angle(raw[:, 1], truth[:, 1], ray[:, 1]))


def measure_ray_share(model, datasets: Sequence, *, progress: bool = True) -> RayShare:
    """Fit ``model``'s ray share with the full estimator (defaults, no filter) on rendered ``datasets``.

    The model's nets run alone (any share it records is not taken off), each random pose
    scored alone. UserError when fewer than :data:`MIN_HEADS` heads are found or their
    azimuths spread less than :data:`MIN_AZIMUTH_SPREAD_DEG`, or a share comes out beyond
    what a model may record (:data:`~stereohead.model.folder.MAX_RAY_SHARE`).
    """
    from stereohead.runtime.estimator import Estimator

    nets = model.with_inference(ray_share=(0.0, 0.0))
    records = run_estimator_on(lambda rig: Estimator(rig, nets, filter=False, report=lambda message: None),
                               datasets, progress=progress)
    heads = int((records.found & (records.iou >= IOU_FOUND)).sum())
    if heads < MIN_HEADS:
        raise UserError(f"the estimator found {heads} heads in {len(records)} frames; a ray share needs at least "
                        f"{MIN_HEADS}")
    fit = fit_ray_share(records)
    if fit.pan.spread < MIN_AZIMUTH_SPREAD_DEG:
        raise UserError(f"the heads found spread over {fit.pan.spread:.1f} deg of azimuth (standard deviation); a ray "
                        f"share needs at least {MIN_AZIMUTH_SPREAD_DEG:g}: fit on renders with heads across the image "
                        "(--scenario robot)")
    for name, f in (("pan", fit.pan), ("tilt", fit.tilt)):
        if not abs(f.b) <= MAX_RAY_SHARE:
            raise UserError(f"the fitted {name} share {f.b:+.2f} (+-{f.b_error:.2f}) is beyond +-{MAX_RAY_SHARE:g}, "
                            "more than a pose against the ray: these renders cannot tell it")
    return fit
