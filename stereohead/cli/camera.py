"""Real-camera commands: ``calibrate``, ``rectify`` and ``rig convert``."""

from __future__ import annotations

import argparse
from pathlib import Path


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


def _cmd_calibrate(args) -> int:

    from stereohead.camera.calibrate import DISTORTION_MODELS, Board, calibrate_stereo, write_report
    from stereohead.camera.rigfile import save_rig

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise ValueError(f"{out} exists; pass --overwrite to replace it")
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
