"""The MakeHuman game-engine skeleton of the ``anny`` assets, and linear blend skinning.

The rig (``rigs/standard/rig.game_engine.json``, 53 bones) places each bone's
head and tail at the centroid of a ``joint-*`` helper cube of the base mesh, so
joints follow an identity's shape targets. The weights
(``weights.game_engine.json``, CC0 like the mesh) give each base-mesh vertex
its bones. Both are read here, restricted to the vertices a template keeps;
:mod:`stereohead.heads.body` turns a posture into bone transforms and skins.

Bones are posed by their *global* rotation in the head frame at rest (the
torso's frame, :mod:`stereohead.pose` axes): a bone whose rotation is not given
inherits its parent's, so fingers follow the hand and feet follow the shin.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from stereohead.heads import makehuman as mh

#: The rig this module reads (one of ``rigs/standard/rig.*.json``).
RIG_NAME = "game_engine"


@dataclass(frozen=True)
class SkeletonTemplate:
    """Bones and skinning weights over a template's vertex rows.

    Attributes
    ----------
    bone_names : tuple of str
        Parents come before their children.
    parents : (B,) int64
        Index of each bone's parent, -1 for the root.
    head_sets, tail_sets : tuple of (k,) int64
        Template rows whose centroid is each bone's head (joint) and tail.
    weights : (S, B) float32
        Per template row, the bones' skinning weights (rows sum to 1, or 0 where
        the rig gives a vertex no bone).
    """

    bone_names: tuple
    parents: np.ndarray
    head_sets: tuple
    tail_sets: tuple
    weights: np.ndarray

    def index(self, name: str) -> int:
        """Index of bone ``name``."""
        return self.bone_names.index(name)

    def joints(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bone heads and tails (B, 3) of a figure whose template rows are at ``positions``."""
        heads = np.stack([positions[s].mean(axis=0) for s in self.head_sets])
        tails = np.stack([positions[s].mean(axis=0) for s in self.tail_sets])
        return heads, tails


@lru_cache(maxsize=1)
def read_rig() -> tuple[dict, dict]:
    """The rig and weights JSON (bone name to definition, bone name to ``[[vertex, weight], ...]``)."""
    folder = mh.mpfb_dir() / "rigs" / "standard"
    with open(folder / f"rig.{RIG_NAME}.json", encoding="utf-8") as fh:
        rig = json.load(fh)
    with open(folder / f"weights.{RIG_NAME}.json", encoding="utf-8") as fh:
        weights = json.load(fh)["weights"]
    return rig, weights


def joint_vertices() -> np.ndarray:
    """Base-mesh vertices of every helper cube or vertex list the rig's joints are placed by."""
    rig, _ = read_rig()
    groups = mh.load_base_mesh().vertex_groups
    out = []
    for bone in rig.values():
        for end in (bone["head"], bone["tail"]):
            out.append(groups[end["cube_name"]] if end["strategy"] == "CUBE" else np.asarray(end["vertex_indices"]))
    return np.unique(np.concatenate(out)).astype(np.int64)


def _ordered(rig: dict) -> list[str]:
    # Parents first (a stable depth-first order from the root), so transforms compose in one pass.
    children: dict[str, list[str]] = {}
    for name in sorted(rig):
        children.setdefault(rig[name]["parent"], []).append(name)
    order, stack = [], list(reversed(children.get("", [])))
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(reversed(children.get(name, [])))
    if len(order) != len(rig):
        raise RuntimeError(f"rig.{RIG_NAME}.json: {len(rig) - len(order)} bones are not reachable from the root")
    return order


#: Bones of the trunk; the others are limbs (arms, hands, legs, feet).
TRUNK_BONES = ("Root", "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head", "clavicle_l", "clavicle_r")


def skeleton_template(rows_of, n_rows: int, trunk_only: np.ndarray | None = None) -> SkeletonTemplate:
    """Restrict the rig and its weights to a template.

    Parameters
    ----------
    rows_of : callable
        Base-mesh vertex indices to template rows (-1 where the template lacks the vertex).
    n_rows : int
        Number of template rows.
    trunk_only : (n_rows,) bool, optional
        Rows that keep only the weights of :data:`TRUNK_BONES`: the rig lets the arms
        pull at the neck a little, and the neck must follow the head alone.
    """
    rig, weights = read_rig()
    groups = mh.load_base_mesh().vertex_groups
    names = _ordered(rig)
    parents = np.array([names.index(rig[n]["parent"]) if rig[n]["parent"] else -1 for n in names], dtype=np.int64)

    def rows(end: dict, bone: str) -> np.ndarray:
        base = groups[end["cube_name"]] if end["strategy"] == "CUBE" else np.asarray(end["vertex_indices"])
        r = rows_of(base)
        if (r < 0).any():
            raise RuntimeError(f"bone {bone!r}: the template lacks vertices of its joint")
        return r

    W = np.zeros((n_rows, len(names)), dtype=np.float64)
    for b, name in enumerate(names):
        pairs = np.asarray(weights.get(name, []), dtype=np.float64).reshape(-1, 2)
        r = rows_of(pairs[:, 0].astype(np.int64))
        ok = r >= 0
        np.add.at(W[:, b], r[ok], pairs[ok, 1])
    if trunk_only is not None:
        limbs = [b for b, n in enumerate(names) if n not in TRUNK_BONES]
        W[np.ix_(np.asarray(trunk_only, bool), limbs)] = 0.0
    total = W.sum(axis=1, keepdims=True)
    W = np.divide(W, total, out=np.zeros_like(W), where=total > 0)
    return SkeletonTemplate(
        bone_names=tuple(names), parents=parents,
        head_sets=tuple(rows(rig[n]["head"], n) for n in names),
        tail_sets=tuple(rows(rig[n]["tail"], n) for n in names),
        weights=W.astype(np.float32),
    )


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction ``a`` onto direction ``b``."""
    a = np.asarray(a, np.float64) / np.linalg.norm(a)
    b = np.asarray(b, np.float64) / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-9:  # opposite: turn by pi about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def bone_transforms(skeleton: SkeletonTemplate, heads: np.ndarray,
                    rotations: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Global rigid transforms of all bones.

    Parameters
    ----------
    skeleton : SkeletonTemplate
    heads : (B, 3) array
        Rest positions of the bones' heads (joints).
    rotations : dict of int to (3, 3)
        Global rotation (in the rest frame) of the bones that are posed; the others inherit.

    Returns
    -------
    R : (B, 3, 3), t : (B, 3)
        A rest point x skinned fully to bone b goes to ``R[b] @ x + t[b]``.
    """
    B = len(skeleton.bone_names)
    R = np.tile(np.eye(3), (B, 1, 1))
    t = np.zeros((B, 3))
    for b in range(B):
        p = skeleton.parents[b]
        Rp, tp = (R[p], t[p]) if p >= 0 else (np.eye(3), np.zeros(3))
        R[b] = rotations.get(b, Rp)
        moved_joint = Rp @ heads[b] + tp  # the joint goes where its parent takes it
        t[b] = moved_joint - R[b] @ heads[b]
    return R, t


def skin(vertices: np.ndarray, weights: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear blend skinning of rest ``vertices`` (N, 3) with per-vertex bone ``weights`` (N, B).

    Only bones that move are evaluated, so a posture that moves arms and legs
    leaves the head and neck bit for bit where they were.
    """
    v = np.asarray(vertices, np.float64)
    out = v.copy()
    moved = ~(np.all(R == np.eye(3), axis=(1, 2)) & ~t.any(axis=1))
    for b in np.flatnonzero(moved):
        w = weights[:, b]
        hit = np.flatnonzero(w > 0)
        if hit.size:
            out[hit] += w[hit, None].astype(np.float64) * (v[hit] @ (R[b] - np.eye(3)).T + t[b])
    return out
