"""Lighting-robustness sweeps: train under some light, score the full estimator under others.

A sweep is a grid that a TOML file names (``stereohead sweep CONFIG.toml --out
DIR``; the shipped presets are listed by :func:`list_presets`)::

    [sweep]
    train_lighting = ["daylight"]          # one model per entry; a list inside an entry = mixed
    test_lighting = ["daylight", "neon", "side-lamp"]
    test_lux = [230, 35]
    inputs = ["gray", "depth+gray", "cog"] # pattern kinds, and "cog" (the second paper's yaw; no training)
    n_train = 200                          # renders per training set
    n_test = 40                            # renders per test cell
    train_identities = "0:20"
    test_identities = "80:100"             # must not overlap the training people
    [render]                               # any `stereohead render` setting, for every set
    spp = 8
    [train]                                # any `stereohead train` setting
    epochs = 3

Further keys: ``train_lux`` (default ``[230]``), ``crops`` (the training patterns'
crops, default ``["truth"]``), ``seed``, ``filter`` (Kalman filter on in scoring,
default false), ``description``; a ``[train_render]`` table of render settings
for the training sets only (e.g. ``window = "head"``: test sets are always full
frames, as the estimator sees them); an ``[axes]`` table of render settings with
lists of alternatives (``resolution = ["320x240", "640x480"]``), each a grid
axis; and named recipes as sub-tables ``[train.NAME]`` (the flat ``[train]`` keys
are common to all), each a grid axis too. A ``[models]`` table of ``name = "MODEL_DIR"``
(``"recommended"``: the shipped model) scores models as they are, beside the trained ones,
on the same test cells.

Every cell renders what it needs, builds the patterns, trains, and runs the full
estimator (its own disparity, detection and crops) on the unseen people. What it
builds goes to a :class:`~stereohead.eval.store.Store` keyed by settings, so a
rerun, or a sweep sharing the store, reuses it; an interrupted sweep carries on
where it stopped. ``DIR/results.json`` and ``DIR/results.csv`` are rewritten as
each cell is done.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path

from stereohead.data import storage
from stereohead.errors import InputNotFoundError, UserError
from stereohead.eval.sweep_results import COG, METRIC_COLUMNS, RESULT_COLUMNS, changed_lighting, write_results
from stereohead.toml import tomllib
from stereohead.train.config import train_config_from

__all__ = ["SweepConfig", "SweepCell", "load_sweep", "list_presets", "plan_sweep", "run_sweep", "RESULT_COLUMNS",
           "METRIC_COLUMNS", "PRESET_DIR", "COG", "changed_lighting"]

#: The shipped sweep configs (``stereohead sweep --list``).
PRESET_DIR = Path(__file__).with_name("sweeps")
#: Render settings the sweep itself sets per set (not for [render], [train_render] or [axes]).
_SWEEP_RENDER_KEYS = ("lighting", "lux", "n", "identities", "seed", "out")
_SWEEP_KEYS = ("description", "train_lighting", "test_lighting", "test_lux", "inputs", "n_train", "n_test",
               "train_identities", "test_identities", "train_lux", "crops", "seed", "filter")
_TABLES = ("sweep", "render", "train_render", "train", "axes", "models")
#: A ``[models]`` entry that names the model shipped with the package.
RECOMMENDED = "recommended"


def _span(value, name: str) -> tuple[int, int]:
    if isinstance(value, str):
        parts = value.split(":")
    elif isinstance(value, (list, tuple)):
        parts = list(value)
    else:
        parts = []
    try:
        lo, hi = (int(v) for v in parts)
    except (TypeError, ValueError):
        raise UserError(f"{name} must be a range like \"0:20\", got {value!r}") from None
    if not 0 <= lo < hi:
        raise UserError(f"{name} must be a range lo:hi with 0 <= lo < hi, got {value!r}")
    return lo, hi


def _strings(value, name: str) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items or not all(isinstance(v, str) and v for v in items):
        raise UserError(f"{name} must be a non-empty list of names, got {value!r}")
    return tuple(items)


def _numbers(value, name: str) -> tuple[float, ...]:
    items = [value] if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    if (not isinstance(items, list) or not items
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in items)):
        raise UserError(f"{name} must be a non-empty list of positive numbers, got {value!r}")
    return tuple(float(v) for v in items)


def _count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UserError(f"{name} must be a whole number >= 1, got {value!r}")
    return value


def lighting_label(entry: tuple[str, ...]) -> str:
    """A training-lighting entry as a column value: ``"daylight"``, ``"daylight+neon"`` (mixed)."""
    return "+".join(entry)


@dataclass(frozen=True)
class SweepConfig:
    """A sweep's grid and fixed settings (see the module docstring for the file's keys).

    Attributes
    ----------
    train_lighting : tuple of tuple of str
        One model per entry; an entry of several presets is one mixed training set.
    test_lighting, test_lux, inputs
        The test axes and the input kinds (``"gray"``, ``"depth"``, ``"depth+gray"``, ``"cog"``).
    render, train_render : dict
        Render settings for every set / for the training sets only.
    axes : dict of str to tuple
        Render setting -> its alternatives, one grid axis each.
    recipes : dict of str to dict
        Recipe name -> ``stereohead train`` settings (TrainConfig fields).
    """

    name: str
    train_lighting: tuple[tuple[str, ...], ...]
    test_lighting: tuple[str, ...]
    test_lux: tuple[float, ...]
    inputs: tuple[str, ...]
    n_train: int = 200
    n_test: int = 40
    train_identities: tuple[int, int] = (0, 20)
    test_identities: tuple[int, int] = (80, 100)
    train_lux: tuple[float, ...] = (230.0,)
    crops: tuple[str, ...] = ("truth",)
    seed: int = 0
    filter: bool = False
    description: str = ""
    render: dict = field(default_factory=dict)
    train_render: dict = field(default_factory=dict)
    axes: dict = field(default_factory=dict)
    recipes: dict = field(default_factory=lambda: {"default": {}})
    models: dict = field(default_factory=dict)
    source: str = ""

    @classmethod
    def from_dict(cls, data: dict, name: str = "sweep", source: str = "") -> "SweepConfig":
        """Parse and check a config's tables (a TOML file's content); bad input raises one ValueError line."""
        unknown = sorted(set(data) - set(_TABLES))
        if unknown:
            raise UserError(f"unknown table(s) {', '.join(unknown)}; known: {', '.join(_TABLES)}")
        sweep = dict(data.get("sweep", {}))
        bad = sorted(set(sweep) - set(_SWEEP_KEYS))
        if bad:
            raise UserError(f"unknown [sweep] key(s) {', '.join(bad)}; known: {', '.join(_SWEEP_KEYS)}")
        models = data.get("models", {})
        if not isinstance(models, dict) or not all(isinstance(v, str) and v for v in models.values()):
            raise UserError('[models] must be a table of name = "MODEL_DIR" (or "recommended")')
        for key in ("train_lighting", "test_lighting", "test_lux", "inputs"):
            trains_nothing = _only_cog(sweep.get("inputs")) or (models and not sweep.get("inputs"))
            if key not in sweep and not (key in ("train_lighting", "inputs") and trains_nothing):
                raise UserError(f"[sweep] needs {key}")
        entries = []
        for entry in sweep.get("train_lighting", []):
            entries.append(_strings(entry, "train_lighting entry"))
        values = {
            "train_lighting": tuple(entries), "test_lighting": _strings(sweep["test_lighting"], "test_lighting"),
            "test_lux": _numbers(sweep["test_lux"], "test_lux"),
            "inputs": _strings(sweep["inputs"], "inputs") if "inputs" in sweep else (), "models": dict(models),
        }
        for key in ("n_train", "n_test"):
            if key in sweep:
                values[key] = _count(sweep[key], key)
        for key in ("train_identities", "test_identities"):
            if key in sweep:
                values[key] = _span(sweep[key], key)
        if "train_lux" in sweep:
            values["train_lux"] = _numbers(sweep["train_lux"], "train_lux")
        if "crops" in sweep:
            values["crops"] = _strings(sweep["crops"], "crops")
        if "seed" in sweep:
            if isinstance(sweep["seed"], bool) or not isinstance(sweep["seed"], int) or sweep["seed"] < 0:
                raise UserError(f"seed must be a whole number >= 0, got {sweep['seed']!r}")
            values["seed"] = sweep["seed"]
        if "filter" in sweep:
            if not isinstance(sweep["filter"], bool):
                raise UserError(f"filter must be true or false, got {sweep['filter']!r}")
            values["filter"] = sweep["filter"]
        values["description"] = str(sweep.get("description", ""))
        for table in ("render", "train_render", "axes"):
            given = data.get(table, {})
            if not isinstance(given, dict):
                raise UserError(f"[{table}] must be a table")
            reserved = sorted(set(given) & set(_SWEEP_RENDER_KEYS))
            if reserved:
                raise UserError(f"[{table}] cannot set {', '.join(reserved)}: the sweep sets them per set "
                                 "(use the [sweep] keys)")
            values[table] = dict(given)
        for key, options in values["axes"].items():
            if not isinstance(options, list) or not options:
                raise UserError(f"[axes] {key} must be a non-empty list of alternatives, got {options!r}")
            values["axes"][key] = tuple(tuple(v) if isinstance(v, list) else v for v in options)
        values["recipes"] = _recipes(data.get("train", {}))
        config = cls(name=name, source=source, **values)
        config.check()
        return config

    def check(self) -> None:
        """Refuse a grid that cannot run, before anything is rendered (one ValueError line)."""
        from stereohead.frontend.pattern import KINDS
        from stereohead.scenes.lighting import load_presets

        kinds = (*KINDS, COG)
        for kind in self.inputs:
            if kind not in kinds:
                raise UserError(f"unknown input kind {kind!r}; choose from {', '.join(kinds)}")
        if len(set(self.inputs)) != len(self.inputs):
            raise UserError("inputs names a kind twice")
        nets = [k for k in self.inputs if k != COG]
        if nets and not self.train_lighting:
            raise UserError("train_lighting is empty, but inputs name networks to train")
        lighting_file = {**self.render, **self.train_render}.get("lighting_file")
        presets = load_presets(lighting_file)
        for light in {*self.test_lighting, *(x for entry in self.train_lighting for x in entry)}:
            if light not in presets:
                raise UserError(f"unknown lighting preset {light!r}; known: {', '.join(sorted(presets))}")
        a, b = self.train_identities, self.test_identities
        if nets and a[0] < b[1] and b[0] < a[1]:
            raise UserError(f"test_identities {b[0]}:{b[1]} overlap train_identities {a[0]}:{a[1]}: "
                             "the test must be of people the nets never saw")
        for name in self.models:
            seen = set(self.model_metadata(name)["training"].get("train_identities", []))
            if seen & set(range(*b)):
                raise UserError(f"model {name} was trained on some of test_identities {b[0]}:{b[1]}: "
                                 "the test must be of people it never saw")
        for crop in self.crops:
            if crop not in ("truth", "detector", "jitter"):
                raise UserError(f"unknown crop {crop!r}; choose from truth, detector, jitter")
        for cell in self.cells():  # every set's render settings and every recipe parse
            if cell.trains:
                cell.train_config()
                cell.train_render_config()
            for light, lux in itertools.product(self.test_lighting, self.test_lux):
                cell.test_render_config(light, lux)

    def model_dir(self, name: str) -> Path:
        """The folder of the given model ``name`` (``[models]``; ``"recommended"``: the shipped one)."""
        from stereohead.runtime.estimator import resolve_model_dir

        given = self.models[name]
        folder = resolve_model_dir(None if given == RECOMMENDED else given)
        if not (folder / "model.json").is_file():
            raise InputNotFoundError(f"[models] {name}: no model folder {folder}")
        return folder

    def model_metadata(self, name: str) -> dict:
        """The ``model.json`` of the given model ``name``."""
        return json.loads((self.model_dir(name) / "model.json").read_text())

    def axis_columns(self) -> tuple[str, ...]:
        """The settings columns beyond :data:`RESULT_COLUMNS`: ``recipe`` when there are several, then the axes."""
        return (("recipe",) if len(self.recipes) > 1 else ()) + tuple(self.axes)

    def cells(self) -> list["SweepCell"]:
        """One cell per model (training light x recipe x axes x net input), then the given models, then ``cog``."""
        combos = [dict(zip(self.axes, values)) for values in itertools.product(*self.axes.values())]
        out = []
        for axes in combos:
            for entry, recipe, kind in itertools.product(self.train_lighting, self.recipes,
                                                         [k for k in self.inputs if k != COG]):
                out.append(SweepCell(self, kind, entry, recipe, axes))
            for name in self.models:  # scored as they are, on the same test cells
                out.append(SweepCell(self, self.model_metadata(name)["inputs"]["kind"], (), "", axes, name))
            if COG in self.inputs:
                out.append(SweepCell(self, COG, (), "", axes))
        return out

    def to_dict(self) -> dict:
        """JSON-able form (what ``results.json`` records)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        return storage.canonical(out)


def _only_cog(inputs) -> bool:
    return isinstance(inputs, list) and inputs == [COG]


def _recipes(table) -> dict[str, dict]:
    if not isinstance(table, dict):
        raise UserError("[train] must be a table")
    common = {k: v for k, v in table.items() if not isinstance(v, dict)}
    named = {k: {**common, **v} for k, v in table.items() if isinstance(v, dict)}
    return named or {"default": common}


@dataclass(frozen=True)
class SweepCell:
    """One model of a sweep (or the network-free ``cog``) and the settings of its data."""

    sweep: SweepConfig
    inputs: str
    train_lighting: tuple[str, ...]
    recipe: str
    axes: dict
    model: str = ""  # a [models] name: scored as it is, not trained

    @property
    def trains(self) -> bool:
        """Whether the cell trains its model (not ``cog``, not a given model)."""
        return self.inputs != COG and not self.model

    def _render(self, **settings):
        from stereohead.render.config import load_config

        return load_config(None, **{**self.sweep.render, **settings, **self.axes})

    def train_render_config(self):
        """The training set's :class:`~stereohead.render.config.RenderConfig`."""
        s = self.sweep
        return self._render(**s.train_render, lighting=list(self.train_lighting), lux=list(s.train_lux),
                            n=s.n_train, identities=s.train_identities, seed=s.seed)

    def test_render_config(self, lighting: str, lux: float):
        """The test set of one light and lux: full frames (the estimator's input), paired poses across cells."""
        s = self.sweep
        return self._render(lighting=[lighting], lux=[lux], n=s.n_test, identities=s.test_identities,
                            seed=s.seed + 1, window=None)

    def train_config(self):
        """The cell's TrainConfig (its recipe, for its input kind)."""
        return train_config_from(self.sweep.recipes[self.recipe], self.inputs)

    def columns(self, lighting: str, lux: float) -> dict:
        """The settings columns of this cell's row under one test light and lux."""
        trained = f"model {self.model}" if self.model else lighting_label(self.train_lighting)
        row = {"train_lighting": trained, "test_lighting": lighting, "test_lux": lux, "inputs": self.inputs}
        if len(self.sweep.recipes) > 1:
            row["recipe"] = self.recipe
        for key, value in self.axes.items():
            row[key] = "x".join(map(str, value)) if isinstance(value, tuple) else value
        return row


def list_presets() -> dict[str, str]:
    """The shipped sweep configs: name -> description."""
    out = {}
    for path in sorted(PRESET_DIR.glob("*.toml")):
        data = tomllib.loads(path.read_text())
        out[path.stem] = str(data.get("sweep", {}).get("description", ""))
    return out


def load_sweep(name_or_path: str | os.PathLike) -> SweepConfig:
    """A sweep config from a TOML file, or a shipped preset by name (:func:`list_presets`)."""
    path = Path(name_or_path)
    if not path.is_file():
        preset = PRESET_DIR / f"{name_or_path}.toml"
        if not preset.is_file():
            raise InputNotFoundError(f"no sweep config {name_or_path}: neither a file nor a preset "
                                    f"({', '.join(list_presets())})")
        path = preset
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path} is not valid TOML ({exc})") from None
    try:
        return SweepConfig.from_dict(data, name=path.stem, source=str(path))
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None


def plan_sweep(config: SweepConfig) -> dict:
    """What the sweep builds at most (before reuse): distinct sets, renders, trainings, result rows."""
    train_sets, test_sets, models = set(), set(), 0
    for cell in config.cells():
        if cell.trains:
            train_sets.add(json.dumps(storage.canonical(cell.train_render_config().settings()), sort_keys=True))
            models += 1
        for light, lux in itertools.product(config.test_lighting, config.test_lux):
            test_sets.add(json.dumps(storage.canonical(cell.test_render_config(light, lux).settings()),
                                     sort_keys=True))
    return {"cells": len(config.cells()) * len(config.test_lighting) * len(config.test_lux),
            "training_sets": len(train_sets), "test_sets": len(test_sets),
            "renders": len(train_sets) * config.n_train + len(test_sets) * config.n_test, "trainings": models}


def _row(cell: SweepCell, lighting: str, lux: float, score: dict) -> dict:
    row = cell.columns(lighting, lux)
    for key in METRIC_COLUMNS[:-1]:
        row[key] = score.get(key)
    row["n"] = score["n_frames"]
    row["n_answered"] = score["n_answered"]
    return row


def _definition(sweep: dict) -> dict:
    """What makes two sweeps the same: their settings, with each recipe as the TrainConfig it names."""
    defaults = {f.name: f.default_factory() if f.default_factory is not MISSING else f.default
                for f in fields(SweepConfig) if f.default is not MISSING or f.default_factory is not MISSING}
    sweep = {**storage.canonical(defaults), **sweep}  # keys added since a results file was written
    out = {k: v for k, v in sweep.items() if k not in ("name", "source", "description", "recipes")}
    try:
        out["recipes"] = {name: {**train_config_from(options, "gray").to_dict(), "inputs": None}
                          for name, options in sweep.get("recipes", {}).items()}
    except ValueError:  # a recipe this version cannot read: compare it as written
        out["recipes"] = sweep.get("recipes")
    return out


def _check_out(out_dir: Path, config: SweepConfig) -> None:
    results = out_dir / "results.json"
    if not results.is_file():
        return
    try:
        old = json.loads(results.read_text())["sweep"]
    except (OSError, ValueError, KeyError):
        raise UserError(f"{results} exists but is not a sweep's results; choose another --out") from None
    if _definition(old) != _definition(config.to_dict()):
        raise UserError(f"{out_dir} holds the results of another sweep ({old.get('name')}, other settings); "
                         "choose another --out")


def run_sweep(config: SweepConfig, out_dir: str | os.PathLike, store_dir: str | os.PathLike | None = None, *,
              progress: bool = True, workers: int = 1, plots: bool = True, say=print) -> dict:
    """Run (or carry on with) a sweep; returns what ``results.json`` holds.

    Parameters
    ----------
    config : SweepConfig
    out_dir : path-like
        Where ``results.json``, ``results.csv`` and the PNGs go; a folder holding
        another sweep's results is refused.
    store_dir : path-like, optional
        The :class:`~stereohead.eval.store.Store` (default ``out_dir/store``); share
        one between sweeps to reuse their data, patterns and models.
    progress : bool
        Progress bars (renders, patterns, training, scoring) on stderr.
    workers : int
        Processes of the pattern builds.
    plots : bool
        Write the heat maps, Figure 3 and the lux curves at the end.
    say : callable
        Receives one line per finished cell.
    """
    from stereohead.eval.store import Store

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _check_out(out, config)
    store = Store(Path(store_dir) if store_dir is not None else out / "store", progress=progress, workers=workers)
    start = time.perf_counter()
    rows: list[dict] = []

    def cost() -> dict:
        built = store.built_cost()
        n_cells = max(len(rows), 1)
        total = sum(r["seconds"] for r in built.values())
        return {"this_run": {"seconds": time.perf_counter() - start, "steps": store.run_cost()},
                "built": built, "built_seconds": total, "built_seconds_per_cell": total / n_cells}

    for cell in config.cells():
        model_dir = config.model_dir(cell.model) if cell.model else None
        if cell.trains:
            train_set = store.dataset(cell.train_render_config())
            pattern_dirs = [store.patterns(train_set, crop) for crop in config.crops]
            model_dir = store.model(pattern_dirs, cell.train_config())
        for light, lux in itertools.product(config.test_lighting, config.test_lux):
            test_set = store.dataset(cell.test_render_config(light, lux))
            score = store.score(test_set, model_dir, method="cog" if cell.inputs == COG else "network",
                                filter=config.filter)
            row = _row(cell, light, lux, score)
            rows.append(row)
            write_results(out, config.to_dict(), config.axis_columns(), rows, cost())
            say(_describe(row))
    doc = {"sweep": config.to_dict(), "rows": rows, "cost": cost()}
    write_results(out, config.to_dict(), config.axis_columns(), rows, doc["cost"])
    if plots:
        from stereohead.eval.sweep_plots import write_plots

        doc["plots"] = [str(p) for p in write_plots(rows, out, config.name)]
    return doc


def _describe(row: dict) -> str:
    def num(v, fmt):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    extra = "".join(f" {k}={row[k]}" for k in row
                    if k not in (*RESULT_COLUMNS, *METRIC_COLUMNS, "n_answered") and row[k] != "")
    return (f"{row['inputs']:<11} trained {row['train_lighting'] or '-':<10} tested {row['test_lighting']:<10} "
            f"{row['test_lux']:>5g} lux{extra}: pan {num(row['pan_mae'], '.2f')} tilt {num(row['tilt_mae'], '.2f')} "
            f"deg, pan<10 {num(row['drr10'], '.1%')}, found {num(row['detection_rate'], '.1%')} (n {row['n']})")


