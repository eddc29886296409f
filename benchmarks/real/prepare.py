r"""Bring the public stereo recordings of people into a folder the real-data bench reads.

Usage::

    python benchmarks/real/prepare.py --sources SNAPSHOTS --out REAL [--only NAME,...] [--recalibrate]
        [--recordings FILE --rigs DIR]

``SNAPSHOTS`` holds each repository of ``recordings.toml`` as a git directory or a checkout,
named ``owner+name`` (a snapshot fetched by the search tool: ``owner+name/repo``) or
``owner/name``. For each recording, in ``REAL/NAME/``:

* ``raw/left``, ``raw/right``: the pairs as they are in the repository;
* ``left/``, ``right/``, ``rig.json``: the pairs rectified with the recording's rig file
  (``stereohead rectify``'s layout).

The rig file is ``benchmarks/real/rigs/NAME.json``, committed: made once by calibrating on the
recording's own board views (``stereohead calibrate``'s function, with the board and square
of ``recordings.toml``, ``--alpha 1``) and kept, so that the hand-drawn boxes stay on the same rectified
pixels; ``--recalibrate`` makes it anew (its report goes to ``REAL/NAME/calibration``).
The images never enter the project: they carry no licence. Recordings of one's own are
prepared the same way from a table of the same keys (``--recordings``), their rig files kept in
``--rigs``.
"""

from __future__ import annotations

import argparse
import fnmatch
import re
import subprocess
import sys
from pathlib import Path

from stereohead.toml import tomllib

HERE = Path(__file__).resolve().parent
RECORDINGS = HERE / "recordings.toml"
RIGS = HERE / "rigs"
#: Rectification keeps every source pixel: a crop to valid pixels cuts off heads near the border.
RECTIFY_ALPHA = 1.0


def load_recordings(path: Path = RECORDINGS) -> dict:
    """The recordings of ``recordings.toml``: name -> its table."""
    with open(path, "rb") as f:
        return tomllib.load(f)


def _source(sources: Path, repo: str) -> tuple[str, Path]:
    """``("git", git_dir)`` or ``("tree", checkout)`` of ``repo`` under ``sources``."""
    owner, name = repo.split("/")
    for candidate in (sources / f"{owner}+{name}" / "repo", sources / f"{owner}+{name}", sources / owner / name):
        if (candidate / "HEAD").is_file() and (candidate / "objects").is_dir():
            return "git", candidate
        if (candidate / ".git").exists():
            return "tree", candidate
    raise SystemExit(f"prepare: no snapshot of {repo} under {sources} (looked for {owner}+{name} and {owner}/{name})")


def _head(kind: str, where: Path) -> str:
    """The commit the snapshot holds."""
    args = ["git", "--git-dir", str(where)] if kind == "git" else ["git", "-C", str(where)]
    return subprocess.run([*args, "rev-parse", "HEAD"], check=True, capture_output=True, text=True).stdout.strip()


def _has_commit(where: Path, commit: str) -> bool:
    """Whether the git directory ``where`` holds ``commit`` (a snapshot may hold history past it)."""
    return subprocess.run(["git", "--git-dir", str(where), "cat-file", "-e", f"{commit}^{{commit}}"],
                          capture_output=True).returncode == 0


def _files(kind: str, where: Path, pattern: str, rev: str = "HEAD") -> list[str]:
    """Repository paths matching ``pattern`` at ``rev``, in natural order (img2 before img10)."""
    if kind == "git":
        listed = subprocess.run(["git", "--git-dir", str(where), "ls-tree", "-r", "--name-only", "-z", rev],
                                check=True, capture_output=True).stdout.decode().split("\0")
    else:
        listed = [str(p.relative_to(where)) for p in where.rglob("*") if p.is_file()]
    found = [p for p in listed if fnmatch.fnmatchcase(p, pattern)]
    return sorted(found, key=_natural)


def _natural(text: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def _copy(kind: str, where: Path, paths: list[str], out: Path, rev: str = "HEAD") -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for i, path in enumerate(paths):
        # numbered names keep the pairs' order for any glob, whatever the repository called them
        target = out / f"{i:03d}{Path(path).suffix.lower()}"
        if not target.exists():
            if kind == "git":
                data = subprocess.run(["git", "--git-dir", str(where), "show", f"{rev}:{path}"], check=True,
                                      capture_output=True).stdout
            else:
                data = (where / path).read_bytes()
            target.write_bytes(data)
        written.append(target)
    return written


def prepare(name: str, spec: dict, sources: Path, out: Path, recalibrate: bool, rigs: Path = RIGS) -> dict:
    """Copy, calibrate (when its rig file is missing or ``recalibrate``) and rectify one recording."""
    from stereohead.camera.calibrate import DISTORTION_MODELS, Board, calibrate_stereo, write_report
    from stereohead.camera.rectify import rectify_folder
    from stereohead.camera.rigfile import save_rig

    kind, where = _source(sources, spec["repo"])
    head, rev, commit = _head(kind, where), "HEAD", spec.get("commit")
    if commit and head != commit:
        if not (kind == "git" and _has_commit(where, commit)):
            # another version may hold other images under the same names: the boxes would not fit
            raise SystemExit(f"prepare: {name}: the snapshot of {spec['repo']} is at {head[:12]}, the boxes were "
                             f"drawn on {commit[:12]}; fetch that commit")
        rev = commit  # a later commit removed or changed the images: read them where the boxes were drawn
    folder = out / name
    pairs = {side: _files(kind, where, spec[side], rev) for side in ("left", "right")}
    if not pairs["left"] or len(pairs["left"]) != len(pairs["right"]):
        raise SystemExit(f"prepare: {name}: {len(pairs['left'])} left and {len(pairs['right'])} right images "
                         f"match {spec['left']!r} / {spec['right']!r}")
    raw = {side: _copy(kind, where, pairs[side], folder / "raw" / side, rev) for side in pairs}
    rig_path = rigs / f"{name}.json"
    if recalibrate or not rig_path.is_file():
        if "calibration_left" in spec:
            views = {side: _copy(kind, where, _files(kind, where, spec[f"calibration_{side}"], rev),
                                 folder / "calibration-views" / side, rev) for side in ("left", "right")}
        else:
            views = raw
        cols, rows = (int(v) for v in spec["board"].split("x"))
        distortion = spec.get("distortion", "plumb_bob")
        if distortion not in DISTORTION_MODELS:
            raise SystemExit(f"prepare: {name}: distortion must be one of {', '.join(DISTORTION_MODELS)}, "
                             f"not {distortion!r}")
        result = calibrate_stereo([str(p) for p in views["left"]], [str(p) for p in views["right"]],
                                  Board(cols, rows, float(spec["square"])), min_views=int(spec.get("min_views", 5)),
                                  alpha=RECTIFY_ALPHA, mono_flags=DISTORTION_MODELS[distortion])
        rigs.mkdir(parents=True, exist_ok=True)
        save_rig(rig_path, result.calibration.rectified_rig(), result.calibration)
        write_report(result, folder / "calibration")
        rep = result.report
        print(f"{name}: calibrated on {len(rep['views_used'])} pairs, stereo RMS {rep['stereo_rms_px']:.3f} px, "
              f"rectified row error {rep['rectified_row_error_px']['mean']:.3f} px -> {rig_path}")
    stats = rectify_folder(rig_path, [str(p) for p in raw["left"]], [str(p) for p in raw["right"]], folder)
    rig = stats["rig"]
    print(f"{name}: {stats['written']} pairs rectified to {rig.width}x{rig.height}, baseline {rig.baseline:.4f} m "
          f"-> {folder}")
    return stats


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sources", required=True, type=Path, help="folder of the repositories' snapshots")
    p.add_argument("--out", required=True, type=Path, help="folder for the recordings (outside the project)")
    p.add_argument("--only", help="comma-separated recording names (default: all)")
    p.add_argument("--recalibrate", action="store_true", help="make the committed rig files anew")
    p.add_argument("--recordings", type=Path, default=RECORDINGS,
                   help="table of the recordings (recordings.toml's keys)")
    p.add_argument("--rigs", type=Path, default=RIGS, help="folder of the recordings' rig files")
    args = p.parse_args(argv)
    if not args.recordings.is_file():
        raise SystemExit(f"prepare: no recordings table at {args.recordings}")
    recordings = load_recordings(args.recordings)
    names = args.only.split(",") if args.only else list(recordings)
    unknown = [n for n in names if n not in recordings]
    if unknown:
        raise SystemExit(f"prepare: unknown recording(s) {', '.join(unknown)}; recordings.toml has "
                         f"{', '.join(recordings)}")
    if args.out.resolve().is_relative_to(HERE.parents[1]):
        raise SystemExit(f"prepare: {args.out} lies inside the project; the recordings carry no licence and "
                         "stay outside it")
    for name in names:
        prepare(name, recordings[name], args.sources, args.out, args.recalibrate, args.rigs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
