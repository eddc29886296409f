"""Real-camera commands: ``calibrate``, ``rectify``, ``rig convert | make | resize`` and ``resize``."""

from __future__ import annotations

import argparse
from pathlib import Path

from stereohead.errors import UserError


def _board_size(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected COLSxROWS such as 9x6, not {text!r}") from None
    return cols, rows


def add_commands(sub) -> None:
    """``calibrate``, ``rectify`` and ``rig convert``: from a real stereo camera to a rig file."""
    p = sub.add_parser(
        "calibrate", help="calibrate a stereo camera from image pairs of a chessboard or ChArUco board",
        description="Find the board in every image pair, calibrate both cameras (intrinsics with distortion) "
                    "and their extrinsics, rectify, and write a rig file for render --rig, rectify and the estimator.")
    p.add_argument("--left", required=True, metavar="GLOB",
                   help="first (left, or upper) camera's images, e.g. 'cal/left*.jpg'")
    p.add_argument("--right", required=True, metavar="GLOB", help="second (right, or lower) camera's images")
    p.add_argument("--board", type=_board_size, default=(9, 6), metavar="COLSxROWS",
                   help="chessboard inner corners (default 9x6); with --charuco the board's squares")
    p.add_argument("--square", type=float, required=True, metavar="METRES", help="edge of one square in metres")
    p.add_argument("--charuco", action="store_true", help="the board is a ChArUco board (cv2.aruco)")
    p.add_argument("--marker", type=float, default=None, metavar="METRES",
                   help="ChArUco marker edge in metres (default 0.75 * square)")
    p.add_argument("--dictionary", default="DICT_5X5_100", help="ChArUco marker dictionary (default DICT_5X5_100)")
    p.add_argument("--out", required=True, metavar="RIG.json", help="rig file to write")
    p.add_argument("--overwrite", action="store_true", help="replace an existing rig file")
    p.add_argument("--report", default=None, metavar="DIR",
                   help="write DIR/calibration.json (errors, views used and rejected) and DIR/rectified_pairs.png")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="rectification scaling: 0 only valid pixels (default), 1 all source pixels")
    p.add_argument("--max-edge-width", type=float, default=5.0, metavar="PX",
                   help="reject views whose board edges are wider than this (blur), pixels (default 5)")
    p.add_argument("--min-views", type=int, default=5, help="fewest usable pairs (default 5)")
    p.add_argument("--distortion", choices=("plumb_bob", "radtan", "rational"), default="plumb_bob",
                   help="lens model: plumb_bob k1 k2 p1 p2 k3 (default), radtan k1 k2 p1 p2 (Kalibr's), "
                        "rational k1..k6 p1 p2 (wide-angle lenses)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("rectify", help="rectify raw image pairs with a rig file's calibration",
                       description="Undistort and rectify image pairs; writes DIR/left/*.png, DIR/right/*.png and "
                                   "DIR/rig.json (the rectified rig, for images taken as they are).")
    p.add_argument("--rig", required=True, metavar="RIG.json", help="rig file with a calibration")
    p.add_argument("--left", required=True, metavar="GLOB", help="first camera's raw images")
    p.add_argument("--right", required=True, metavar="GLOB", help="second camera's raw images")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_rectify)

    p = sub.add_parser("rig", help="rig files: convert from and to other calibration formats")
    rig_sub = p.add_subparsers(dest="rig_command", required=True)
    from stereohead.camera.formats import FORMATS

    c = rig_sub.add_parser(
        "convert", help="convert a calibration between formats",
        description="Read and write stereohead rig files, OpenCV stereo YAML (M1 D1 M2 D2 R T), a pair of ROS "
                    "camera_info YAML files (LEFT.yaml,RIGHT.yaml), Kalibr camchain.yaml and ZED SN<serial>.conf. "
                    "Formats are detected from the content and extension unless given.")
    c.add_argument("input", metavar="IN", help="calibration file (ROS: LEFT.yaml,RIGHT.yaml)")
    c.add_argument("output", metavar="OUT", help="file to write (ROS: LEFT.yaml,RIGHT.yaml)")
    c.add_argument("--from", dest="from_format", choices=FORMATS, default=None, help="input format")
    c.add_argument("--to", dest="to_format", choices=FORMATS, default=None, help="output format")
    c.add_argument("--resolution", default=None, metavar="WxH",
                   help="image size: which of a ZED file's resolutions (default HD, 1280x720); the size of OpenCV "
                        "stereo files, which hold none")
    c.add_argument("--alpha", type=float, default=0.0, help="rectification scaling of a raw calibration (default 0)")
    c.add_argument("--overwrite", action="store_true", help="replace existing output files")
    c.set_defaults(func=_cmd_rig_convert)

    m = rig_sub.add_parser(
        "make", help="write the rig file of a pair that comes rectified, from its figures",
        description="Write a stereohead rig file for rectified pairs from their size, focal length, principal "
                    "point and baseline (what a camera's SDK or a rectification tool reports).")
    m.add_argument("output", metavar="OUT", help="rig file to write")
    m.add_argument("--size", required=True, metavar="WxH", help="rectified image size, e.g. 2048x1024")
    m.add_argument("--focal", required=True, type=float, metavar="PX", help="focal length in pixels (fx = fy)")
    m.add_argument("--principal", default=None, metavar="CX,CY",
                   help="principal point in pixels (default: the image centre)")
    m.add_argument("--baseline", required=True, type=float, metavar="METRES", help="baseline in metres")
    m.add_argument("--orientation", choices=("horizontal", "vertical"), default="horizontal",
                   help="second camera to the right (horizontal, default) or below (vertical)")
    m.add_argument("--overwrite", action="store_true", help="replace an existing rig file")
    m.set_defaults(func=_cmd_rig_make)

    r = rig_sub.add_parser(
        "resize", help="the rig of a rectified pair cropped and scaled to a working size",
        description="Write the rig file of a rectified rig's images cropped (black margins, say) and scaled "
                    "(to the model's working resolution). The file records the crop and scale, so that "
                    "`stereohead resize` brings the large rig's pairs to it.")
    r.add_argument("input", metavar="IN", help="rig file of the large rectified pairs")
    r.add_argument("output", metavar="OUT", help="rig file to write")
    size = r.add_mutually_exclusive_group(required=True)
    size.add_argument("--scale", type=float, default=None, help="scale factor, e.g. 0.25")
    size.add_argument("--width", type=int, default=None, help="width of the result in pixels")
    crop = r.add_mutually_exclusive_group()
    crop.add_argument("--crop", default=None, metavar="X0,Y0,X1,Y1",
                      help="part of the large images to keep, pixels (exclusive ends); default all")
    crop.add_argument("--trim-black", default=None, metavar="LEFT,RIGHT",
                      help="one rectified pair (two image files): crop away the all-black borders they share")
    r.add_argument("--overwrite", action="store_true", help="replace an existing rig file")
    r.set_defaults(func=_cmd_rig_resize)

    p = sub.add_parser("resize", help="crop and scale rectified pairs as a resized rig file says",
                       description="Bring rectified pairs of a large rig to the working size of a rig file made "
                                   "by `stereohead rig resize` (its crop, then its scale, area-averaged). Writes "
                                   "OUT/left, OUT/right and OUT/rig.json, as `stereohead rectify` does.")
    p.add_argument("--rig", required=True, metavar="RIG.json", help="rig file from `stereohead rig resize`")
    p.add_argument("--left", required=True, metavar="GLOB", help="left rectified images")
    p.add_argument("--right", required=True, metavar="GLOB", help="right rectified images")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_resize)


def _cmd_calibrate(args) -> int:

    from stereohead.camera.calibrate import DISTORTION_MODELS, Board, calibrate_stereo, write_report
    from stereohead.camera.rigfile import save_rig

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    board = Board(args.board[0], args.board[1], args.square, "charuco" if args.charuco else "chessboard",
                  args.marker, args.dictionary)
    result = calibrate_stereo(args.left, args.right, board, alpha=args.alpha, max_edge_width=args.max_edge_width,
                              min_views=args.min_views, mono_flags=DISTORTION_MODELS[args.distortion],
                              progress=not args.quiet)
    rep = result.report
    for r in rep["views_rejected"]:
        print(f"rejected {r['left']} / {r['right']}: {r['reason']} ({r.get('detail', '')})")
    rig = result.calibration.rectified_rig()
    save_rig(out, rig, result.calibration)
    row = rep["rectified_row_error_px"]
    print(f"{out}: {len(rep['views_used'])} pairs used, {len(rep['views_rejected'])} rejected; stereo RMS "
          f"{rep['stereo_rms_px']:.3f} px (cameras alone {rep['mono_rms_px']['left']:.3f}, "
          f"{rep['mono_rms_px']['right']:.3f}); rectified {row['axis']} error mean {row['mean']:.3f} px, "
          f"max {row['max']:.3f} px")
    print(f"rectified rig: {rig.width}x{rig.height}, fx {rig.fx:.2f} fy {rig.fy:.2f} cx {rig.cx:.2f} cy {rig.cy:.2f}, "
          f"{rig.orientation} baseline {rig.baseline:.4f} m")
    if args.report:
        print(f"report: {write_report(result, args.report) / 'calibration.json'}")
    return 0


def _cmd_rectify(args) -> int:
    from stereohead.camera.rectify import rectify_folder

    stats = rectify_folder(args.rig, args.left, args.right, args.out, progress=not args.quiet)
    for r in stats["unpaired"]:
        print(f"skipped {r['left'] or r['right']}: {r['detail']}")
    print(f"{args.out}: {stats['written']} rectified pairs, rig {stats['rig']}")
    return 0


def _cmd_rig_convert(args) -> int:
    from stereohead.camera.formats import convert

    info = convert(args.input, args.output, args.from_format, args.to_format, resolution=args.resolution,
                   alpha=args.alpha, overwrite=args.overwrite)
    print(f"{args.input} ({info['from']}) -> {args.output} ({info['to']}); rectified rig: {info['rig']}")
    return 0


def _pixels_pair(text: str, what: str) -> tuple[float, float]:
    parts = text.lower().replace("x", ",").split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise UserError(f"{what} must be two numbers, e.g. 2048x1024 or 1023.5,511.5, not {text!r}") from None
    return a, b


def _cmd_rig_make(args) -> int:
    from stereohead.camera.rigfile import save_rig
    from stereohead.rig import StereoRig

    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    w, h = _pixels_pair(args.size, "--size")
    if w != int(w) or h != int(h):
        raise UserError(f"--size must be whole pixels, not {args.size}")
    cx, cy = _pixels_pair(args.principal, "--principal") if args.principal else ((w - 1) / 2, (h - 1) / 2)
    rig = StereoRig(int(w), int(h), args.focal, args.focal, cx, cy, args.baseline, args.orientation)
    save_rig(out, rig)
    print(f"{out}: rectified {rig.width}x{rig.height}, f {rig.fx:.1f} px, principal point ({cx:.1f}, {cy:.1f}), "
          f"{rig.orientation} baseline {rig.baseline:.4f} m")
    return 0


def _cmd_rig_resize(args) -> int:
    import cv2

    from stereohead.camera.resize import load_resize, resize_rig, trim_black
    from stereohead.camera.rigfile import load_rig, save_rig

    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise UserError(f"{out} exists; pass --overwrite to replace it")
    if load_resize(args.input) is not None:
        raise UserError(f"{args.input} is a resized rig already; resize the rig it was made from")
    rig = load_rig(args.input)
    crop = None
    if args.crop:
        try:
            crop = tuple(int(v) for v in args.crop.split(","))
        except ValueError:
            crop = ()
        if len(crop) != 4:
            raise UserError(f"--crop must be X0,Y0,X1,Y1 in whole pixels, not {args.crop!r}")
    elif args.trim_black:
        paths = args.trim_black.split(",")
        if len(paths) != 2:
            raise UserError(f"--trim-black takes LEFT,RIGHT image files, not {args.trim_black!r}")
        images = [cv2.imread(p, cv2.IMREAD_UNCHANGED) for p in paths]
        for p, image in zip(paths, images):
            if image is None:
                raise UserError(f"cannot read image {p}")
            if image.shape[1::-1] != (rig.width, rig.height):
                raise UserError(f"{p} is {image.shape[1]}x{image.shape[0]}, the rig {rig.width}x{rig.height}")
        crop = trim_black(*images)
    small, resize = resize_rig(rig, scale=args.scale, crop=crop, width=args.width)
    save_rig(out, small, resize=resize)
    x0, y0, x1, y1 = resize.crop
    print(f"{out}: {rig.width}x{rig.height} cropped to {x0},{y0},{x1},{y1} and scaled by {resize.scale:.4g} -> "
          f"{small.width}x{small.height}, f {small.fx:.2f} px, principal point ({small.cx:.2f}, {small.cy:.2f}), "
          f"baseline {small.baseline:.4f} m")
    return 0


def _cmd_resize(args) -> int:
    from stereohead.camera.resize import load_resize, resize_folder
    from stereohead.camera.rigfile import load_rig

    resize = load_resize(args.rig)
    if resize is None:
        raise UserError(f"{args.rig} records no resize; make one with `stereohead rig resize`")
    stats = resize_folder(resize, load_rig(args.rig), args.left, args.right, args.out, progress=not args.quiet)
    for r in stats["unpaired"]:
        print(f"skipped {r['left'] or r['right']}: {r['detail']}")
    print(f"{args.out}: {stats['written']} pairs at {resize.size[0]}x{resize.size[1]}, rig {args.out}/rig.json")
    return 0
