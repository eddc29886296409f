"""Rectifying folders of raw image pairs with a rig file (``stereohead rectify``)."""

from __future__ import annotations

from pathlib import Path

import cv2

from stereohead.camera.calibrate import pair_images
from stereohead.camera.rigfile import load_calibration, load_rig, save_rig
from stereohead.errors import UserError

__all__ = ["rectify_folder", "map_pair_folder"]


def map_pair_folder(transform, left, right, out_dir: str | Path, rig, desc: str, progress: bool = False) -> dict:
    """Write ``transform(left_image, right_image)`` of every pair matching ``left`` / ``right`` into ``out_dir``.

    ``out_dir/left/STEM.png`` and ``out_dir/right/STEM.png`` (lossless; the stems of the source
    files) and ``out_dir/rig.json`` (``rig``, the rig of the written images, without a
    calibration). A ``ValueError`` of ``transform`` is reported with the pair's files.

    Returns
    -------
    dict
        ``{"written": pairs written, "unpaired": images without a partner}``.
    """
    from tqdm import tqdm

    pairs, unpaired = pair_images(left, right)
    out = Path(out_dir)
    for side in ("left", "right"):
        (out / side).mkdir(parents=True, exist_ok=True)
    written = 0
    for lp, rp in tqdm(pairs, desc=desc, unit="pair", disable=not progress):
        images = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in (lp, rp)]
        for p, image in zip((lp, rp), images):
            if image is None:
                raise UserError(f"cannot read image {p}")
        try:
            a, b = transform(*images)
        except ValueError as exc:
            raise UserError(f"{lp} / {rp}: {exc}") from None
        for side, p, image in (("left", lp, a), ("right", rp, b)):
            target = out / side / f"{p.stem}.png"
            if not cv2.imwrite(str(target), image):
                raise UserError(f"cannot write {target}")
        written += 1
    save_rig(out / "rig.json", rig)
    return {"written": written, "unpaired": unpaired}


def rectify_folder(rig_path: str | Path, left, right, out_dir: str | Path, progress: bool = False) -> dict:
    """Rectify every image pair matching ``left`` / ``right`` into ``out_dir``.

    Writes ``out_dir/left/STEM.png`` and ``out_dir/right/STEM.png`` (lossless; the stems of the
    raw files) and ``out_dir/rig.json``: the rectified rig without a calibration, so that the
    written images are taken as they are. Re-running rewrites the same bytes.

    Returns
    -------
    dict
        ``{"written": pairs written, "unpaired": images without a partner, "rig": StereoRig}``.

    Raises
    ------
    ValueError
        The rig file has no calibration (its images come rectified), an image cannot be read or
        has another size than the calibration's.
    """
    cal = load_calibration(rig_path)
    if cal is None:
        raise UserError(f"rig file {rig_path} has no calibration: its images are rectified already")
    rig = load_rig(rig_path)
    stats = map_pair_folder(cal.rectify, left, right, out_dir, rig, "rectify", progress)
    return {**stats, "rig": rig}
