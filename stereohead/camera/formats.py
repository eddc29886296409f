"""Reading and writing the stereo calibration formats people already have (``stereohead rig convert``).

* ``stereohead``: this package's rig file (:mod:`stereohead.camera.rigfile`).
* ``opencv``: OpenCV ``cv2.FileStorage`` YAML with ``M1 D1 M2 D2 R T`` (and ``R1 R2 P1 P2 Q``), as
  OpenCV's ``samples/cpp/stereo_calib.cpp`` writes it: one file, or its two files
  ``intrinsics.yml,extrinsics.yml``. The sample stores no image size: this package adds
  ``image_width`` and ``image_height``; reading a file without them needs ``resolution``.
* ``ros``: a pair ``LEFT.yaml,RIGHT.yaml`` of ROS ``camera_info`` files (camera_calibration_parsers:
  ``image_width image_height camera_name camera_matrix distortion_model distortion_coefficients
  rectification_matrix projection_matrix``); the files' rectification (R, P) is kept.
* ``kalibr``: a Kalibr ``camchain.yaml``, cameras ``cam0`` and ``cam1``, ``pinhole`` with ``radtan``
  distortion (``intrinsics: [fu, fv, pu, pv]``, ``distortion_coeffs: [k1, k2, r1, r2]``,
  ``resolution: [w, h]``; ``cam1.T_cn_cnm1`` maps cam0 points into cam1, OpenCV's R and T).
* ``zed``: a Stereolabs ``SN<serial>.conf``: ``[LEFT_CAM_<RES>]`` / ``[RIGHT_CAM_<RES>]`` with
  ``fx fy cx cy k1 k2 p1 p2 k3`` per resolution, ``[STEREO]`` with ``Baseline`` (mm), ``TY TZ`` (mm)
  and ``RX_<RES> CV_<RES> RZ_<RES>`` (a Rodrigues vector), read as Stereolabs'
  ``zed-opencv-native`` sample reads them: ``T = [-Baseline, TY, TZ]``, ``R = Rodrigues(RX, CV, RZ)``.

Formats without a rectification (Kalibr, ZED, OpenCV's intrinsics alone) are rectified with
``cv2.stereoRectify`` (``CALIB_ZERO_DISPARITY``, ``alpha``).
"""

from __future__ import annotations

import configparser
from pathlib import Path

import cv2
import numpy as np

from stereohead.camera.rigfile import StereoCalibration, load_calibration, load_rig, save_rig
from stereohead.errors import InputNotFoundError, UserError
from stereohead.rig import StereoRig

__all__ = ["FORMATS", "ZED_RESOLUTIONS", "detect_format", "read_calibration", "write_calibration", "convert"]

FORMATS = ("stereohead", "opencv", "ros", "kalibr", "zed")
#: Stereolabs' resolution names and the image size of one camera.
ZED_RESOLUTIONS = {"2K": (2208, 1242), "FHD": (1920, 1080), "HD": (1280, 720), "VGA": (672, 376)}
#: Distortion coefficients each format holds (OpenCV order k1 k2 p1 p2 k3 k4 k5 k6).
_HOLDS = {"kalibr": 4, "zed": 5, "ros": 8, "opencv": 14, "stereohead": 14}


def _paths(spec: str) -> list[Path]:
    return [Path(p) for p in str(spec).split(",") if p]


def detect_format(spec: str, reading: bool) -> str:
    """The format of ``spec`` (a path, or two comma-separated paths).

    Told from its content when reading and from its name when writing.
    """
    paths = _paths(spec)
    if len(paths) == 2:
        if reading:
            if not paths[0].is_file():
                raise InputNotFoundError(f"calibration file {paths[0]} does not exist")
            text = paths[0].read_text(errors="replace")
            if "camera_matrix" in text:
                return "ros"
            if "M1" in text or "%YAML:1.0" in text:
                return "opencv"
            raise UserError(f"cannot tell the calibration format of {spec}; "
                             f"name it with --from ({', '.join(FORMATS)})")
        return "opencv" if any(p.suffix == ".yml" and p.stem in ("intrinsics", "extrinsics") for p in paths) else "ros"
    if len(paths) != 1:
        raise UserError(f"expected one file or two comma-separated files, got {spec!r}")
    path = paths[0]
    if reading:
        if not path.is_file():
            raise InputNotFoundError(f"calibration file {path} does not exist")
        text = path.read_text(errors="replace")
        if text.lstrip().startswith("{"):
            return "stereohead"
        if "[LEFT_CAM_" in text or "[STEREO]" in text:
            return "zed"
        if "cam0:" in text and "intrinsics" in text:
            return "kalibr"
        if "M1" in text and "D1" in text:
            return "opencv"
        if "camera_matrix" in text and "projection_matrix" in text:
            raise UserError(f"{path} is one ROS camera_info file; give both cameras' files as LEFT.yaml,RIGHT.yaml")
        raise UserError(f"cannot tell the calibration format of {path}; name it with --from ({', '.join(FORMATS)})")
    if path.suffix == ".json":
        return "stereohead"
    if path.suffix == ".conf":
        return "zed"
    if "camchain" in path.name:
        return "kalibr"
    if path.suffix in (".yml", ".yaml", ".xml"):
        return "opencv"
    raise UserError(f"cannot tell which format to write {path} in; name it with --to ({', '.join(FORMATS)})")


# --------------------------------------------------------------------------------------- reading


def _size(resolution) -> tuple[int, int] | None:
    if resolution is None or isinstance(resolution, tuple):
        return resolution
    try:
        w, h = (int(v) for v in str(resolution).lower().split("x"))
    except ValueError:
        raise UserError(f"expected a resolution WIDTHxHEIGHT such as 1280x720, got {resolution!r}") from None
    return w, h


def _matrix(data, key: str, where: Path, shape: tuple[int, ...] | None = None) -> np.ndarray:
    try:
        a = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"{where}: {key} is not numeric") from None
    if shape is not None:
        if a.size != int(np.prod(shape)):
            raise UserError(f"{where}: {key} must hold {'x'.join(map(str, shape))} values, got {a.size}")
        a = a.reshape(shape)
    return a


def _yaml(path: Path) -> dict:
    import yaml

    if not path.is_file():
        raise InputNotFoundError(f"calibration file {path} does not exist")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise UserError(f"{path} is not YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(doc, dict):
        raise UserError(f"{path} holds no YAML mapping")
    return doc


def _need(doc: dict, keys, where: Path) -> None:
    missing = [k for k in keys if k not in doc]
    if missing:
        raise UserError(f"{where} lacks key(s) {', '.join(missing)}")


def _read_opencv(paths: list[Path], size, alpha: float) -> StereoCalibration:
    nodes: dict[str, np.ndarray] = {}
    for path in paths:
        if not path.is_file():
            raise InputNotFoundError(f"calibration file {path} does not exist")
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        if not fs.isOpened():
            raise UserError(f"OpenCV cannot read {path} as a FileStorage file")
        try:
            for key in ("M1", "D1", "M2", "D2", "R", "T", "R1", "R2", "P1", "P2", "image_width", "image_height"):
                node = fs.getNode(key)
                if node.empty():
                    continue
                nodes[key] = np.asarray(node.real()) if node.isReal() or node.isInt() else np.asarray(node.mat())
        finally:
            fs.release()
    where = paths[0] if len(paths) == 1 else Path(",".join(map(str, paths)))
    _need(nodes, ("M1", "D1", "M2", "D2", "R", "T"), where)
    if "image_width" in nodes and "image_height" in nodes:
        file_size = (int(nodes["image_width"]), int(nodes["image_height"]))
        if size is not None and size != file_size:
            raise UserError(f"{where} is for {file_size[0]}x{file_size[1]} images, not {size[0]}x{size[1]}")
        size = file_size
    if size is None:
        raise UserError(f"{where} holds no image size (OpenCV's stereo sample stores none); give --resolution WxH")
    K1, D1, K2, D2 = (_matrix(nodes[k], k, where) for k in ("M1", "D1", "M2", "D2"))
    if all(k in nodes for k in ("R1", "R2", "P1", "P2")):
        cal = StereoCalibration.from_rectification(K1, D1, K2, D2, nodes["R1"], nodes["R2"], nodes["P1"],
                                                   nodes["P2"], size)
        if _zero_disparity(cal):
            # the file's own R and T, not the ones recovered from its rectification (rounding)
            cal.R, cal.T = _matrix(nodes["R"], "R", where, (3, 3)), _matrix(nodes["T"], "T", where, (3,))
            return cal
    return StereoCalibration.from_raw(K1, D1, K2, D2, nodes["R"], nodes["T"], size, alpha)


def _zero_disparity(cal: StereoCalibration) -> bool:
    """Whether the rectification gives both cameras one K (rectified with CALIB_ZERO_DISPARITY)."""
    return bool(np.allclose(cal.P1[:, :3], cal.P2[:, :3], rtol=1e-9, atol=1e-9))


def _read_ros(paths: list[Path], alpha: float) -> StereoCalibration:
    if len(paths) != 2:
        raise UserError("ROS camera_info calibrations are two files: give LEFT.yaml,RIGHT.yaml")
    cams = []
    for path in paths:
        doc = _yaml(path)
        _need(doc, ("image_width", "image_height", "camera_matrix", "distortion_coefficients",
                    "rectification_matrix", "projection_matrix"), path)
        model = doc.get("distortion_model", "plumb_bob")
        if model not in ("plumb_bob", "rational_polynomial"):
            raise UserError(f"{path}: distortion_model {model!r} is not supported (plumb_bob, rational_polynomial)")
        get = {k: doc[k]["data"] if isinstance(doc[k], dict) and "data" in doc[k] else None
               for k in ("camera_matrix", "distortion_coefficients", "rectification_matrix", "projection_matrix")}
        missing = [k for k, v in get.items() if v is None]
        if missing:
            raise UserError(f"{path}: {', '.join(missing)} lack(s) 'data'")
        cams.append({"size": (int(doc["image_width"]), int(doc["image_height"])),
                     "K": _matrix(get["camera_matrix"], "camera_matrix", path, (3, 3)),
                     "D": _matrix(get["distortion_coefficients"], "distortion_coefficients", path).ravel(),
                     "R": _matrix(get["rectification_matrix"], "rectification_matrix", path, (3, 3)),
                     "P": _matrix(get["projection_matrix"], "projection_matrix", path, (3, 4))})
    a, b = cams
    if a["size"] != b["size"]:
        raise UserError(f"{paths[0]} and {paths[1]} are for different image sizes {a['size']} and {b['size']}")
    if a["D"].size == 0:
        a["D"] = np.zeros(5)
    if b["D"].size == 0:
        b["D"] = np.zeros(5)
    cal = StereoCalibration.from_rectification(a["K"], a["D"], b["K"], b["D"], a["R"], b["R"], a["P"], b["P"],
                                               a["size"])
    if not _zero_disparity(cal):  # not this package's rectified rig: rectify the raw calibration again
        cal = StereoCalibration.from_raw(cal.K1, cal.D1, cal.K2, cal.D2, cal.R, cal.T, cal.image_size, alpha)
    return cal


def _read_kalibr(path: Path, alpha: float) -> StereoCalibration:
    doc = _yaml(path)
    _need(doc, ("cam0", "cam1"), path)
    cams = []
    for name in ("cam0", "cam1"):
        cam = doc[name]
        where = f"{path} {name}"
        if not isinstance(cam, dict):
            raise UserError(f"{where} is not a mapping")
        _need(cam, ("camera_model", "intrinsics", "distortion_model", "distortion_coeffs", "resolution"), Path(where))
        if cam["camera_model"] != "pinhole":
            raise UserError(f"{where}: camera_model {cam['camera_model']!r} is not supported (pinhole)")
        if cam["distortion_model"] not in ("radtan", "none"):
            raise UserError(f"{where}: distortion_model {cam['distortion_model']!r} is not supported (radtan)")
        fu, fv, pu, pv = _matrix(cam["intrinsics"], "intrinsics", Path(where), (4,))
        D = _matrix(cam["distortion_coeffs"] or [0, 0, 0, 0], "distortion_coeffs", Path(where), (4,))
        cams.append((np.array([[fu, 0, pu], [0, fv, pv], [0, 0, 1]]), D, tuple(int(v) for v in cam["resolution"])))
    if cams[0][2] != cams[1][2]:
        raise UserError(f"{path}: cam0 and cam1 have different resolutions {cams[0][2]} and {cams[1][2]}")
    if "T_cn_cnm1" not in doc["cam1"]:
        raise UserError(f"{path}: cam1 lacks T_cn_cnm1 (the transformation from cam0 to cam1)")
    T = _matrix(doc["cam1"]["T_cn_cnm1"], "T_cn_cnm1", path, (4, 4))
    return StereoCalibration.from_raw(cams[0][0], cams[0][1], cams[1][0], cams[1][1], T[:3, :3], T[:3, 3],
                                      cams[0][2], alpha)


def _read_zed(path: Path, size, alpha: float) -> StereoCalibration:
    conf = configparser.ConfigParser()
    conf.optionxform = str  # keys are case-sensitive (Baseline, TY, CV_HD)
    try:
        conf.read_string(path.read_text())
    except configparser.Error as exc:
        raise UserError(f"{path} is not a ZED calibration file: {str(exc).splitlines()[0]}") from None
    present = [r for r in ZED_RESOLUTIONS if conf.has_section(f"LEFT_CAM_{r}") and conf.has_section(f"RIGHT_CAM_{r}")]
    if not present:
        raise UserError(f"{path} has no [LEFT_CAM_<RES>] and [RIGHT_CAM_<RES>] sections for "
                         f"{', '.join(ZED_RESOLUTIONS)}")
    if size is not None:
        names = [r for r, s in ZED_RESOLUTIONS.items() if s == size]
        if not names or names[0] not in present:
            known = ", ".join(f"{r} {w}x{h}" for r, (w, h) in ZED_RESOLUTIONS.items() if r in present)
            raise UserError(f"{path} has no calibration for {size[0]}x{size[1]}; it has {known}")
        res = names[0]
    else:
        res = "HD" if "HD" in present else present[0]  # Stereolabs' sample defaults to HD
    if not conf.has_section("STEREO"):
        raise UserError(f"{path} lacks the [STEREO] section")
    stereo = conf["STEREO"]

    def number(section, key: str, default: float | None = None) -> float:
        if key not in section:
            if default is None:
                raise UserError(f"{path}: [{section.name}] lacks {key}")
            return default
        try:
            return float(section[key])
        except ValueError:
            raise UserError(f"{path}: [{section.name}] {key} = {section[key]!r} is not a number") from None

    cams = []
    for side in ("LEFT", "RIGHT"):
        s = conf[f"{side}_CAM_{res}"]
        K = np.array([[number(s, "fx"), 0, number(s, "cx")], [0, number(s, "fy"), number(s, "cy")], [0, 0, 1]])
        cams.append((K, np.array([number(s, k, 0.0) for k in ("k1", "k2", "p1", "p2", "k3")])))
    mm = 1e-3
    T = np.array([-number(stereo, "Baseline"), number(stereo, f"TY_{res}", number(stereo, "TY", 0.0)),
                  number(stereo, f"TZ_{res}", number(stereo, "TZ", 0.0))]) * mm
    rvec = np.array([number(stereo, f"RX_{res}", 0.0), number(stereo, f"CV_{res}", 0.0),
                     number(stereo, f"RZ_{res}", 0.0)])
    R, _ = cv2.Rodrigues(rvec)
    return StereoCalibration.from_raw(cams[0][0], cams[0][1], cams[1][0], cams[1][1], R, T, ZED_RESOLUTIONS[res],
                                      alpha)


def read_calibration(spec: str, fmt: str | None = None, resolution=None,
                     alpha: float = 0.0) -> tuple[StereoCalibration | None, StereoRig, str]:
    """Read a calibration in any of :data:`FORMATS`; returns ``(calibration, rectified rig, format)``.

    The calibration is None for a stereohead rig file without one (a rig whose images come rectified).
    """
    fmt = fmt or detect_format(spec, reading=True)
    if fmt not in FORMATS:
        raise UserError(f"unknown calibration format {fmt!r}; known: {', '.join(FORMATS)}")
    paths, size = _paths(spec), _size(resolution)
    if fmt != "ros" and not (fmt == "opencv" and len(paths) == 2) and len(paths) != 1:
        raise UserError(f"a {fmt} calibration is one file, got {spec!r}")
    if fmt == "stereohead":
        cal = load_calibration(paths[0])
        return cal, load_rig(paths[0]), fmt
    cal = {"opencv": lambda: _read_opencv(paths, size, alpha), "ros": lambda: _read_ros(paths, alpha),
           "kalibr": lambda: _read_kalibr(paths[0], alpha), "zed": lambda: _read_zed(paths[0], size, alpha)}[fmt]()
    try:
        return cal, cal.rectified_rig(), fmt
    except ValueError as exc:
        hint = " (is the calibration's T in metres?)" if "baseline" in str(exc) else ""
        raise UserError(f"{spec}: {exc}{hint}") from None


# --------------------------------------------------------------------------------------- writing


def _check_holds(cal: StereoCalibration, fmt: str) -> None:
    n = _HOLDS[fmt]
    for name, D in (("D1", cal.D1), ("D2", cal.D2)):
        extra = np.asarray(D).ravel()[n:]
        if np.any(extra != 0):
            raise UserError(f"{fmt} holds {n} distortion coefficients (k1 k2 p1 p2{' k3' if n >= 5 else ''}); "
                             f"{name} has {np.asarray(D).size} with non-zero ones beyond: converting would change "
                             "the calibration (calibrate with --distortion radtan for Kalibr)")


def _coeffs(D: np.ndarray, n: int) -> list[float]:
    d = list(np.asarray(D, np.float64).ravel()) + [0.0] * n
    return [float(v) for v in d[:n]]


def _write_opencv(paths: list[Path], cal: StereoCalibration) -> None:
    w, h = cal.image_size
    groups = ([("M1", cal.K1), ("D1", cal.D1.reshape(1, -1)), ("M2", cal.K2), ("D2", cal.D2.reshape(1, -1))],
              [("R", cal.R), ("T", cal.T.reshape(3, 1)), ("R1", cal.R1), ("R2", cal.R2), ("P1", cal.P1),
               ("P2", cal.P2), ("Q", cal.Q)])
    files = [(paths[0], groups[0] + groups[1])] if len(paths) == 1 else list(zip(paths, groups))
    for path, items in files:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise UserError(f"cannot write {path}")
        try:
            for key, value in items:
                fs.write(key, np.asarray(value, np.float64))
            if any(k == "M1" for k, _v in items):
                fs.write("image_width", int(w))
                fs.write("image_height", int(h))
        finally:
            fs.release()


def _ros_text(name: str, size, K, D, R, P) -> str:
    import yaml

    D = np.asarray(D, np.float64).ravel()
    model = "plumb_bob" if D.size <= 5 else "rational_polynomial"
    D = _coeffs(D, 5 if D.size <= 5 else 8)

    def m(a, rows, cols):
        return {"rows": rows, "cols": cols, "data": [float(v) for v in np.asarray(a, np.float64).ravel()]}

    doc = {"image_width": int(size[0]), "image_height": int(size[1]), "camera_name": name,
           "camera_matrix": m(K, 3, 3), "distortion_model": model, "distortion_coefficients": m(D, 1, len(D)),
           "rectification_matrix": m(R, 3, 3), "projection_matrix": m(P, 3, 4)}
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def _kalibr_text(cal: StereoCalibration) -> str:
    import yaml

    w, h = cal.image_size
    doc = {}
    for k, (K, D) in enumerate(((cal.K1, cal.D1), (cal.K2, cal.D2))):
        cam = {}
        if k == 1:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = cal.R, cal.T
            cam["T_cn_cnm1"] = [[float(v) for v in row] for row in T]
        cam.update({"cam_overlaps": [1 - k], "camera_model": "pinhole", "distortion_coeffs": _coeffs(D, 4),
                    "distortion_model": "radtan",
                    "intrinsics": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])],
                    "resolution": [int(w), int(h)], "rostopic": f"/cam{k}/image_raw"})
        doc[f"cam{k}"] = cam
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def _zed_text(cal: StereoCalibration) -> str:
    names = [r for r, s in ZED_RESOLUTIONS.items() if s == tuple(cal.image_size)]
    if not names:
        raise UserError(f"a ZED calibration is for {', '.join(f'{w}x{h}' for w, h in ZED_RESOLUTIONS.values())}; "
                         f"this one is for {cal.image_size[0]}x{cal.image_size[1]}")
    res = names[0]
    lines = []
    for side, K, D in (("LEFT", cal.K1, cal.D1), ("RIGHT", cal.K2, cal.D2)):
        k1, k2, p1, p2, k3 = _coeffs(D, 5)
        fx, fy, cx, cy = (float(v) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
        lines += [f"[{side}_CAM_{res}]", f"fx={fx!r}", f"fy={fy!r}", f"cx={cx!r}", f"cy={cy!r}",
                  f"k1={k1!r}", f"k2={k2!r}", f"p1={p1!r}", f"p2={p2!r}", f"k3={k3!r}", ""]
    rvec = cv2.Rodrigues(np.asarray(cal.R, np.float64))[0].ravel()
    T = np.asarray(cal.T, np.float64).ravel() * 1e3  # millimetres
    lines += ["[STEREO]", f"Baseline={float(-T[0])!r}", f"TY={float(T[1])!r}", f"TZ={float(T[2])!r}",
              f"CV_{res}={float(rvec[1])!r}", f"RX_{res}={float(rvec[0])!r}", f"RZ_{res}={float(rvec[2])!r}", ""]
    return "\n".join(lines)


def write_calibration(spec: str, cal: StereoCalibration | None, rig: StereoRig, fmt: str | None = None,
                      overwrite: bool = False) -> str:
    """Write a calibration in ``fmt`` (default: from the name of ``spec``); returns the format.

    A rig without calibration is written as the ideal camera it describes (no distortion).
    """
    fmt = fmt or detect_format(spec, reading=False)
    if fmt not in FORMATS:
        raise UserError(f"unknown calibration format {fmt!r}; known: {', '.join(FORMATS)}")
    paths = _paths(spec)
    if fmt == "ros" and len(paths) != 2:
        raise UserError("a ROS calibration is two camera_info files: give LEFT.yaml,RIGHT.yaml")
    if fmt not in ("ros", "opencv") and len(paths) != 1:
        raise UserError(f"a {fmt} calibration is one file, got {spec!r}")
    for path in paths:
        if path.exists() and not overwrite:
            raise UserError(f"{path} exists; pass --overwrite to replace it")
        if not path.parent.is_dir():
            raise InputNotFoundError(f"folder {path.parent} does not exist")
    if fmt == "stereohead":
        save_rig(paths[0], rig, cal)
        return fmt
    cal = cal if cal is not None else StereoCalibration.from_rig(rig)
    _check_holds(cal, fmt)
    if fmt == "opencv":
        _write_opencv(paths, cal)
    elif fmt == "ros":
        for path, name, K, D, R, P in ((paths[0], "left", cal.K1, cal.D1, cal.R1, cal.P1),
                                       (paths[1], "right", cal.K2, cal.D2, cal.R2, cal.P2)):
            path.write_text(_ros_text(name, cal.image_size, K, D, R, P))
    elif fmt == "kalibr":
        paths[0].write_text(_kalibr_text(cal))
    else:
        paths[0].write_text(_zed_text(cal))
    return fmt


def convert(source: str, target: str, from_format: str | None = None, to_format: str | None = None,
            resolution=None, alpha: float = 0.0, overwrite: bool = False) -> dict:
    """Read ``source`` and write it as ``target``; returns ``{"from", "to", "rig"}``."""
    cal, rig, src = read_calibration(source, from_format, resolution, alpha)
    dst = write_calibration(target, cal, rig, to_format, overwrite)
    return {"from": src, "to": dst, "rig": rig}

