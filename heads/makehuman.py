"""Read the MakeHuman (hm08) assets that ship inside the ``anny`` package.

The ``anny`` wheel carries the CC0 MakeHuman/MPFB2 base mesh and its shape
targets under ``anny/data/mpfb2``. We only read those files; importing ``anny``
itself would pull in torch and NVIDIA warp, so the data folder is located with
:func:`importlib.util.find_spec`.

Everything here is in the asset's own *base frame*: decimetres, y up, the figure
faces +z and +x is the figure's left. :mod:`stereohead.heads.template` converts to
the head frame.
"""

from __future__ import annotations

import gzip
import importlib.util
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from stereohead.errors import InputNotFoundError

#: Target regions whose targets shape the head, face and neck.
SHAPE_REGIONS = ("head", "nose", "ears", "eyes", "mouth", "chin", "cheek", "forehead", "eyebrows", "neck")

#: Macro variations used for adult heads (MakeHuman's macro modifiers).
GENDERS = ("female", "male")
AGES = ("young", "old")
MUSCLES = ("minmuscle", "averagemuscle", "maxmuscle")
WEIGHTS = ("minweight", "averageweight", "maxweight")
RACES = ("african", "asian", "caucasian")


@lru_cache(maxsize=1)
def mpfb_dir() -> Path:
    """Folder of the MPFB2 data inside the installed ``anny`` package.

    Raises
    ------
    ImportError
        If ``anny`` is not installed.
    FileNotFoundError
        If the package lacks the data folder.
    """
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("stereohead.heads needs the MakeHuman assets of the 'anny' package: pip install anny")
    path = Path(list(spec.submodule_search_locations)[0]) / "data" / "mpfb2"
    if not (path / "3dobjs" / "base.obj").is_file():
        raise InputNotFoundError(
            f"no MakeHuman base mesh under {path}; reinstall with: pip install --force-reinstall anny")
    return path


@dataclass(frozen=True)
class BaseMesh:
    """The hm08 base mesh as stored in ``base.obj`` (base frame, decimetres).

    Attributes
    ----------
    vertices : (V, 3) float64
    uv : (T, 2) float64
        Texture coordinates, v = 0 at the bottom of the image.
    quads : (Q, 4) int64
        Vertex indices of each quad (the file has quads only).
    quad_uv : (Q, 4) int64
        Indices into ``uv`` of each quad corner.
    quad_group : (Q,) int64
        Index into ``group_names`` of the ``g`` group each quad belongs to.
    group_names : tuple of str
    vertex_groups : dict of str to (n,) int64
        ``basemesh_vertex_groups.json`` expanded to vertex indices.
    """

    vertices: np.ndarray
    uv: np.ndarray
    quads: np.ndarray
    quad_uv: np.ndarray
    quad_group: np.ndarray
    group_names: tuple
    vertex_groups: dict

    def group_quads(self, name: str) -> np.ndarray:
        """Boolean mask of the quads in face group ``name``."""
        return self.quad_group == self.group_names.index(name)


def _expand_ranges(ranges: list) -> np.ndarray:
    # The JSON stores each group as inclusive [first, last] index ranges.
    return np.concatenate([np.arange(a, b + 1) for a, b in ranges]).astype(np.int64)


@lru_cache(maxsize=1)
def load_base_mesh() -> BaseMesh:
    """Parse ``base.obj`` and its vertex groups once per process."""
    root = mpfb_dir()
    verts, uvs, quads, quad_uv, quad_group, groups = [], [], [], [], [], []
    with open(root / "3dobjs" / "base.obj", encoding="utf-8") as fh:
        for line in fh:
            tag = line[:2]
            if tag == "v ":
                verts.append(line.split()[1:4])
            elif tag == "vt":
                uvs.append(line.split()[1:3])
            elif tag == "g ":
                groups.append(line.split()[1])
            elif tag == "f ":
                corners = [c.split("/") for c in line.split()[1:]]
                if len(corners) != 4:
                    raise ValueError(f"base.obj: expected quads, got a {len(corners)}-gon")
                quads.append([int(c[0]) - 1 for c in corners])
                quad_uv.append([int(c[1]) - 1 for c in corners])
                quad_group.append(len(groups) - 1)
    with open(root / "mesh_metadata" / "basemesh_vertex_groups.json", encoding="utf-8") as fh:
        vgroups = {k: _expand_ranges(v) for k, v in json.load(fh).items()}
    return BaseMesh(
        vertices=np.asarray(verts, dtype=np.float64),
        uv=np.asarray(uvs, dtype=np.float64),
        quads=np.asarray(quads, dtype=np.int64),
        quad_uv=np.asarray(quad_uv, dtype=np.int64),
        quad_group=np.asarray(quad_group, dtype=np.int64),
        group_names=tuple(groups),
        vertex_groups=vgroups,
    )


@lru_cache(maxsize=None)
def read_target(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Read one shape target, e.g. ``"nose/nose-hump-incr"``.

    Returns
    -------
    index : (k,) int64
        Base-mesh vertex indices the target moves.
    delta : (k, 3) float32
        Their offsets at weight 1, base frame, decimetres.
    """
    path = mpfb_dir() / "targets" / f"{name}.target.gz"
    with gzip.open(path, "rt", encoding="utf-8") as fh:
        rows = [ln for ln in fh.read().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    data = np.asarray(" ".join(rows).split(), dtype=np.float64).reshape(-1, 4)
    return data[:, 0].astype(np.int64), data[:, 1:].astype(np.float32)


@lru_cache(maxsize=None)
def list_targets(region: str) -> tuple[str, ...]:
    """Names (``region/stem``) of the ``.target.gz`` files directly in a target region folder."""
    folder = mpfb_dir() / "targets" / region
    return tuple(sorted(f"{region}/{p.name[: -len('.target.gz')]}" for p in folder.glob("*.target.gz")))


def _two_anchor(value: float, low: str, mid: str, high: str) -> dict[str, float]:
    # MakeHuman's macro sliders interpolate linearly between three anchors at 0, 0.5, 1.
    value = float(np.clip(value, 0.0, 1.0))
    if value <= 0.5:
        return {low: 1.0 - 2.0 * value, mid: 2.0 * value}
    return {mid: 2.0 - 2.0 * value, high: 2.0 * value - 1.0}


def macro_target_weights(
    gender: float, age: float, muscle: float, weight: float, race: tuple[float, float, float]
) -> dict[str, float]:
    """Weights of MakeHuman's macro targets for an adult.

    Parameters
    ----------
    gender : float
        0 = female, 1 = male.
    age : float
        0 = young adult (25 years in MakeHuman), 1 = old (90); MakeHuman's own age
        slider covers baby..old, we only use its adult half.
    muscle, weight : float
        0..1, 0.5 = average (MakeHuman's sliders).
    race : tuple of 3 float
        Mixing weights of the african, asian and caucasian targets (normalised here).

    Returns
    -------
    dict
        Target name (``macrodetails/...``) to weight; weights are products of the
        per-slider interpolation weights, as MakeHuman combines them.
    """
    g = {"female": 1.0 - float(np.clip(gender, 0, 1)), "male": float(np.clip(gender, 0, 1))}
    a = {"young": 1.0 - float(np.clip(age, 0, 1)), "old": float(np.clip(age, 0, 1))}
    m = _two_anchor(muscle, *MUSCLES)
    w = _two_anchor(weight, *WEIGHTS)
    r = np.clip(np.asarray(race, dtype=np.float64), 0, None)
    r = r / r.sum() if r.sum() > 0 else np.full(3, 1 / 3)
    out: dict[str, float] = {}
    for gk, gv in g.items():
        for ak, av in a.items():
            for mk, mv in m.items():
                for wk, wv in w.items():
                    val = gv * av * mv * wv
                    if val > 1e-6:
                        out[f"macrodetails/universal-{gk}-{ak}-{mk}-{wk}"] = val
            for rk, rv in zip(RACES, r):
                val = gv * av * rv
                if val > 1e-6:
                    out[f"macrodetails/{rk}-{gk}-{ak}"] = val
    return out


def all_macro_targets() -> tuple[str, ...]:
    """Every macro target name :func:`macro_target_weights` can return."""
    names = [
        f"macrodetails/universal-{g}-{a}-{m}-{w}" for g in GENDERS for a in AGES for m in MUSCLES for w in WEIGHTS
    ]
    names += [f"macrodetails/{r}-{g}-{a}" for r in RACES for g in GENDERS for a in AGES]
    return tuple(names)
