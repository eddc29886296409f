"""The first paper's test protocols on renders: multi-user, new user, changed lighting, robot scenario.

Seemann, Nickel and Stiefelhagen (2004) recorded two collections, and this module
renders them as closely as the renderer can:

* **Portrait View**: 10 people sitting about 2 m from the camera, looking around freely
  (the ``sequence`` sampler), about 500 frames each at 640x480, once under daylight and
  once under artificial light (the ``side-lamp`` preset: a lamp beside the person and
  fluorescent tubes, as the paper's neon room with a lamp "next to the person").
* **Robot Scenario**: 6 people at 2.5-4.5 m (the ``robot`` scenario), about 1000 frames
  each at 640x480.

and scores the full estimator (its own disparity, detection and crops; no Kalman
filter) as the paper's tables do:

* ``multi-user`` (Tables 1 and 2): trained and tested on disjoint frames of the same
  people (a seeded fifth of every sequence's frames held out).
* ``new-user`` (Tables 1 and 2): each person left out in turn, trained on the others;
  the mean over the folds.
* ``changed-lighting`` (Figure 3): trained on every person's daylight sequence, tested
  on their artificial-light sequence (as the paper did: the same people, another light).
* ``robot`` (Tables 3 and 4): multi-user and new user on the Robot Scenario.

The training patterns are the estimator's own detector crops of the training frames,
as the paper's system extracted its heads. Everything goes through a
:class:`~stereohead.eval.store.Store`, so a protocol resumes and reuses what it built;
``fraction`` scales the frames per person (the people stay) for a quicker look.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereohead.data import storage
from stereohead.errors import UserError
from stereohead.eval.paper import PAPER
from stereohead.eval.store import FrameSplit, Store
from stereohead.eval.sweep_results import pool_figures

__all__ = ["Collection", "COLLECTIONS", "PROTOCOLS", "PAPER", "run_protocol", "pose_statistics",
           "write_tables", "format_tables"]


@dataclass(frozen=True)
class Collection:
    """One of the paper's recordings, as renders: who, where, under which light, how many frames."""

    name: str
    people: int
    frames: int
    scenario: str
    lighting: tuple[str, ...]
    first_identity: int
    seed: int
    lux: float = 230.0

    def identities(self) -> list[int]:
        """The people's identity ids (unseen by the default training range 0:80 and the validation suite)."""
        return list(range(self.first_identity, self.first_identity + self.people))

    def frames_per_sequence(self, fraction: float) -> int:
        """Frames of each person's sequence at ``fraction`` of the paper's size (at least 10)."""
        return max(10, round(self.frames * fraction))

    def render_config(self, identity: int, lighting: str, fraction: float, render: dict | None = None):
        """The :class:`~stereohead.render.config.RenderConfig` of one person's sequence under one light.

        ``render`` changes other render settings (e.g. ``{"resolution": "320x240"}``).
        """
        from stereohead.render.config import load_config
        from stereohead.scenes.poses import FPS

        if identity not in self.identities():
            raise UserError(f"identity {identity} is not one of {self.name}'s people "
                            f"({self.first_identity}-{self.first_identity + self.people - 1})")
        n = self.frames_per_sequence(fraction)
        # A fraction keeps the paper's stretch of looking around and films it at a lower frame rate:
        # frame k is the full-size sequence's frame k * frames / n, so the poses stay as spread.
        # A seed per person and light: every sequence is its own recording, with its own motion and
        # placement. (The motion and the scene follow the seed alone, whoever is rendered: with one
        # seed per light, every person made the same motion in the same place, so a new user's test
        # poses were all in training, on other faces, under the same light.)
        person = identity - self.first_identity
        seed = self.seed + len(self.lighting) * person + self.lighting.index(lighting)
        fixed = {"n": n, "sequence_length": n, "identities": (identity, identity + 1), "lighting": [lighting],
                 "seed": seed, "frame_rate": FPS * n / self.frames}
        clash = sorted(set(render or {}) & {*fixed, "out"})
        if clash:
            raise UserError(f"a protocol sets {', '.join(clash)} itself")
        # one seed per light: a person's two sequences are two recordings, not the same motion relit
        return load_config(None, **{"sampler": "sequence", "lux": [self.lux], "scenario": [self.scenario],
                                    "resolution": "640x480", "shard_size": 50, **(render or {}), **fixed})


COLLECTIONS = {
    "portrait": Collection("portrait", people=10, frames=500, scenario="portrait",
                           lighting=("daylight", "side-lamp"), first_identity=300, seed=2300),
    "robot": Collection("robot", people=6, frames=1000, scenario="robot", lighting=("neon",),
                        first_identity=320, seed=2400),
}
#: Protocol -> (collection, kind of test, what the paper calls it).
PROTOCOLS = {
    "multi-user": ("portrait", "multi-user", "Portrait View, multi-user (Tables 1 and 2)"),
    "new-user": ("portrait", "new-user", "Portrait View, new user (Tables 1 and 2)"),
    "changed-lighting": ("portrait", "changed-lighting", "Portrait View, changed lighting (Figure 3)"),
    "robot": ("robot", "both", "Robot Scenario, multi-user and new user (Tables 3 and 4)"),
}
#: How the tables name the recipes of :data:`~stereohead.train.config.RECIPES`.
RECIPE_NAMES = {"paper": "perceptrons", "recommended": "CNN recipe"}
#: Frames of every sequence held out for the multi-user tests.
MULTI_USER_SPLIT = FrameSplit(test_share=0.2, seed=0)


def _fold_mean(folds: list[dict]) -> dict:
    """The mean over the folds of each figure (the paper's "mean over the ten" of the new-user test)."""
    out = {"n": sum(f["n"] for f in folds), "folds": folds}
    for key in ("pan_mae", "tilt_mae", "roll_mae", "drr10", "drr20", "detection_rate"):
        values = [f[key] for f in folds if f[key] is not None]
        out[key] = float(np.mean(values)) if values else None
    return out


def pose_statistics(datasets: list[Path]) -> dict:
    """The rendered poses of a collection: per angle mean, spread, percentiles and the shares near the front."""
    from stereohead.data.renders import open_dataset

    poses = []
    for path in datasets:
        ds = open_dataset(path)
        poses.extend(np.asarray(s.pose, np.float64) for s in ds)
    poses = np.array(poses).reshape(-1, 3)
    out = {"n": len(poses)}
    for k, angle in enumerate(("pan", "tilt", "roll")):
        v = poses[:, k]
        out[angle] = {"mean": float(v.mean()), "std": float(v.std()), "mean_abs": float(np.abs(v).mean()),
                      "p5": float(np.percentile(v, 5)), "p50": float(np.median(v)),
                      "p95": float(np.percentile(v, 95)), "within15": float(np.mean(np.abs(v) <= 15)),
                      "within30": float(np.mean(np.abs(v) <= 30)), "beyond60": float(np.mean(np.abs(v) > 60))}
    out["histogram"] = {angle: np.histogram(poses[:, k], bins=np.arange(-90, 91, 10))[0].tolist()
                        for k, angle in enumerate(("pan", "tilt", "roll"))}
    return out


def plot_poses(stats: dict, out_png: Path, title: str) -> Path:
    """Histograms of the rendered pan, tilt and roll (10-degree bins)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), constrained_layout=True)
    edges = np.arange(-90, 91, 10)
    for ax, angle in zip(axes, ("pan", "tilt", "roll")):
        counts = np.array(stats["histogram"][angle])
        ax.bar(edges[:-1] + 5, 100 * counts / max(counts.sum(), 1), width=9)
        s = stats[angle]
        ax.set(xlabel=f"{angle} (deg)", ylabel="share of frames (%)",
               title=f"{angle}: mean |angle| {s['mean_abs']:.1f}, 90 % in [{s['p5']:.0f}, {s['p95']:.0f}]")
    fig.suptitle(title, fontsize=9)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png


def run_protocol(name: str, out_dir: str | os.PathLike, *, fraction: float = 1.0,
                 recipes: tuple[str, ...] = ("paper",), inputs: tuple[str, ...] = ("gray", "depth", "depth+gray"),
                 anchor: str | None = None, detector: str | None = None, render: dict | None = None,
                 train: dict | None = None, depth: str = "stereo", scoring: str = "estimator",
                 store_dir: str | os.PathLike | None = None, progress: bool = True, workers: int = 1,
                 say=print) -> dict:
    """Render, train and score one of :data:`PROTOCOLS`; writes ``DIR/results/NAME.json`` and the tables.

    Parameters
    ----------
    name : str
        ``multi-user``, ``new-user``, ``changed-lighting`` or ``robot``.
    out_dir : path-like
        Gets ``tables.md`` and ``tables.json`` (every protocol run into it so far) and
        the pose histograms ``poses-COLLECTION.png``.
    fraction : float
        Share of the paper's frames per person, in (0, 1].
    recipes : tuple of str
        :data:`~stereohead.train.config.RECIPES` to train (``paper``: its perceptrons).
    inputs : tuple of str
        Pattern kinds.
    anchor : str, optional
        Depth anchor of the patterns (default: the package's; ``percentile`` is the paper's nose tip).
    detector : str, optional
        Head detector of the training crops and of the estimator (default: the estimator's;
        ``skin`` finds the face's skin blob, as the paper's system did).
    render : dict, optional
        Render settings that differ from the protocol's (``resolution``, ``spp``, ...).
    train : dict, optional
        Training settings on top of each recipe's (TrainConfig fields, e.g. ``{"standardize": False}``).
    depth : {"stereo", "exact"}
        The patterns' depth; ``exact`` (the renderer's) needs ``scoring="patterns"``.
    scoring : {"estimator", "patterns"}
        The full estimator on the test frames (the protocol's), or the model on the test
        frames' own patterns (the same crops as training; what exact depth can be scored on).
    store_dir : path-like, optional
        The store (default ``out_dir/store``); share it with sweeps or other protocol folders.
    """
    from stereohead.frontend.detect import DEFAULT_DETECTOR, DETECTORS
    from stereohead.frontend.pattern import DEFAULT_ANCHOR, KINDS, check_anchor
    from stereohead.train.config import RECIPES, train_config_from

    if name not in PROTOCOLS:
        raise UserError(f"unknown protocol {name!r}; choose one of {', '.join(PROTOCOLS)}")
    if not (isinstance(fraction, (int, float)) and 0 < fraction <= 1):
        raise UserError(f"fraction must be in (0, 1], got {fraction!r}")
    for r in recipes:
        if r not in RECIPES:
            raise UserError(f"unknown recipe {r!r}; choose one of {', '.join(RECIPES)}")
    for k in inputs:
        if k not in KINDS:
            raise UserError(f"unknown input kind {k!r}; choose one of {', '.join(KINDS)}")
    anchor = check_anchor(anchor or DEFAULT_ANCHOR)
    if scoring not in ("estimator", "patterns"):
        raise UserError(f"unknown scoring {scoring!r}; choose estimator or patterns")
    if depth not in ("stereo", "exact"):
        raise UserError(f"unknown depth source {depth!r}; choose stereo or exact")
    if depth == "exact" and scoring == "estimator":
        raise UserError("the estimator only has stereo depth: exact-depth patterns need scoring on patterns")
    detector = detector or DEFAULT_DETECTOR
    if detector not in DETECTORS:
        raise UserError(f"unknown detector {detector!r}; choose one of {', '.join(DETECTORS)}")
    for r in recipes:
        train_config_from({"recipe": r, **(train or {})}, inputs[0] if inputs else "gray")  # bad settings: now
    collection_name, test, title = PROTOCOLS[name]
    collection = COLLECTIONS[collection_name]
    people = collection.identities()
    configs = {(p, light): collection.render_config(p, light, fraction, render)  # bad settings: before any writing
               for p in people for light in collection.lighting}
    out = Path(out_dir)
    setup = json.loads(json.dumps(
        {"format": "stereohead-protocol", "format_version": 1, "protocol": name, "title": title,
         "collection": {**collection.__dict__, "lighting": list(collection.lighting),
                        "frames_per_sequence": collection.frames_per_sequence(fraction)},
         "fraction": fraction, "anchor": anchor, "detector": detector, "depth": depth, "scoring": scoring,
         "render": dict(render or {}), "train": dict(train or {})}))
    path = out / "results" / f"{name}.json"
    earlier = json.loads(path.read_text()) if path.is_file() else None
    if earlier is not None:
        differ = [k for k in setup if earlier.get(k) != setup[k]]
        if differ:  # its tables would be replaced: refuse before any work
            raise UserError(f"{path} holds {name} with other {', '.join(differ)}; give another --out")
    out.mkdir(parents=True, exist_ok=True)
    store = Store(Path(store_dir) if store_dir is not None else out / "store", progress=progress, workers=workers)
    start = time.perf_counter()
    sets = {key: store.dataset(config) for key, config in configs.items()}
    patterns = {key: store.patterns(path, crop="detector", anchor=anchor, detector=detector, depth=depth)
                for key, path in sets.items()}
    stats = pose_statistics(list(sets.values()))
    plot_poses(stats, out / f"poses-{collection.name}.png",
               f"{collection.name}: poses of the rendered sequences ({stats['n']} frames)")

    def model(keys, recipe, kind, split=None):
        config = train_config_from({"recipe": recipe, **(train or {})}, kind)
        return store.model([patterns[k] for k in keys], config, split)

    def score(model_dir, keys, split=None):
        if scoring == "patterns":
            scores = [store.pattern_score(patterns[k], model_dir, split=split) for k in keys]
        else:
            scores = [store.score(sets[k], model_dir, split=split, detector=detector) for k in keys]
        return pool_figures(scores, frames="n_frames")

    tests = ("multi-user", "new-user") if test == "both" else (test,)
    results: dict = {}
    for recipe in recipes:
        for kind in inputs:
            for t in tests:
                everyone = sorted(sets)
                if t == "multi-user":
                    figures = score(model(everyone, recipe, kind, MULTI_USER_SPLIT), everyone, MULTI_USER_SPLIT)
                elif t == "new-user":
                    folds = []
                    for p in people:
                        held = [k for k in everyone if k[0] == p]
                        m = model([k for k in everyone if k[0] != p], recipe, kind)
                        folds.append({"identity": p, **score(m, held)})
                    figures = _fold_mean(folds)
                else:  # changed lighting: trained under the first light, tested under the others
                    trained = [k for k in everyone if k[1] == collection.lighting[0]]
                    changed = [k for k in everyone if k[1] != collection.lighting[0]]
                    m = model(trained, recipe, kind)
                    figures = {**score(m, changed), "trained_light": score(m, trained)}
                results.setdefault(t, {}).setdefault(recipe, {})[kind] = figures
                say(f"{collection.name} {t}, {recipe} {kind}: pan {_num(figures['pan_mae'])} / tilt "
                    f"{_num(figures['tilt_mae'])} deg, pan<10 {_pct(figures['drr10'])}, pan<20 "
                    f"{_pct(figures['drr20'])}, found {_pct(figures['detection_rate'])}")
    artefacts = store.artefacts()
    if earlier is not None:
        # the same protocol with other recipes or inputs: its figures join the earlier ones in one table
        merged = earlier["results"]
        for t, by_recipe in results.items():
            for recipe, by_kind in by_recipe.items():
                merged.setdefault(t, {}).setdefault(recipe, {}).update(by_kind)
        results = merged
        artefacts = {**earlier.get("artefacts", {}), **artefacts}
        recipes = tuple(dict.fromkeys([*earlier["recipes"], *recipes]))
        inputs = tuple(dict.fromkeys([*earlier["inputs"], *inputs]))
    doc = {**setup, "recipes": list(recipes), "inputs": list(inputs), "results": results, "poses": stats,
           "artefacts": artefacts,
           "cost": {"this_run_seconds": time.perf_counter() - start,
                    "built": store.built_cost(artefacts),
                    "this_run": store.run_cost()}}
    (out / "results").mkdir(exist_ok=True)
    storage.atomic_write(path, (json.dumps(doc, indent=1) + "\n").encode(), prefix=".protocol-")
    write_tables(out)
    return doc


def _num(v) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.1f}"


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def format_tables(docs: list[dict]) -> str:
    """Markdown: per protocol and test, ours (per recipe) beside the paper's, pan / tilt and the recognition rates."""
    lines = []
    for doc in docs:
        c = doc["collection"]
        for test, by_recipe in doc["results"].items():
            paper = PAPER[(c["name"], test)]
            recipes = list(by_recipe)
            changes = [f"detector {doc['detector']}"] if doc.get("detector", "disparity") != "disparity" else []
            changes += [f"{doc['depth']} depth"] if doc.get("depth", "stereo") != "stereo" else []
            changes += ["scored on the test frames' patterns, not the estimator"] if doc.get(
                "scoring", "estimator") != "estimator" else []
            changes += [f"{k} {v}" for k, v in {**doc.get("render", {}), **doc.get("train", {})}.items()]
            lines += [f"### {c['name']}: {test} ({paper['source']})", "",
                      f"{c['people']} people, {c['frames_per_sequence']} frames a sequence "
                      f"({' and '.join(c['lighting'])}; fraction {doc['fraction']:g} of the paper's), anchor "
                      f"{doc['anchor']}{''.join('; ' + x for x in changes)}; the full estimator, pan / tilt MAE "
                      "(deg), pan within 10 / 20 deg, heads found", "",
                      "| input | " + " | ".join(f"ours, {RECIPE_NAMES.get(r, r)}" for r in recipes) + " | paper |",
                      "|---|" + "---|" * (len(recipes) + 1)]
            kinds = list(dict.fromkeys(k for r in recipes for k in by_recipe[r]))
            for kind in kinds:
                cells = []
                for r in recipes:
                    f = by_recipe[r].get(kind)
                    cells.append("" if f is None else f"{_num(f['pan_mae'])} / {_num(f['tilt_mae'])}; "
                                 f"{_pct(f['drr10'])} / {_pct(f['drr20'])}; {_pct(f['detection_rate'])}")
                pan, tilt = paper.get(kind, (None, None))
                cells.append(f"{_num(pan)} / {_num(tilt)}")
                lines.append(f"| {kind} | " + " | ".join(cells) + " |")
            lines += ["", f"Paper's direction recognition rates: {_pct(paper['drr'][0])} / {_pct(paper['drr'][1])}.",
                      ""]
        s = doc["poses"]
        lines += [f"Poses of the {c['name']} renders ({s['n']} frames): " + "; ".join(
            f"{a} mean |{a}| {s[a]['mean_abs']:.1f} deg, 90 % in [{s[a]['p5']:.0f}, {s[a]['p95']:.0f}]"
            for a in ("pan", "tilt", "roll")) + f"; |pan| <= 30 deg in {_pct(s['pan']['within30'])}, "
            f"> 60 deg in {_pct(s['pan']['beyond60'])} ([poses-{c['name']}.png](poses-{c['name']}.png)).", ""]
        built = doc["cost"]["built"]
        lines += ["Cost: " + ", ".join(f"{k} {v['count']} ({v['seconds'] / 60:.1f} min"
                                       + (f", {v['renders']} renders" if v["renders"] else "") + ")"
                                       for k, v in built.items()) + ".", ""]
    return "\n".join(lines)


def write_tables(out_dir: str | os.PathLike) -> Path:
    """``tables.md`` and ``tables.json`` from every ``results/*.json`` in ``out_dir``."""
    out = Path(out_dir)
    docs = [json.loads(p.read_text()) for p in sorted((out / "results").glob("*.json"))]
    text = "# The paper's protocols on renders\n\n" + format_tables(docs)
    storage.atomic_write(out / "tables.md", text.encode(), prefix=".protocol-")
    storage.atomic_write(out / "tables.json", (json.dumps({d["protocol"]: d for d in docs}, indent=1) + "\n").encode(),
                         prefix=".protocol-")
    return out / "tables.md"
