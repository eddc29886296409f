"""The package's shape: one public face, the robot side apart from the data side, no import circles.

The import rule, read from the source with ``ast`` (nothing is imported to check
it), every import counted, also those inside functions:

* the design's stages run one way, ``heads``, ``scenes`` -> ``render`` ->
  ``patterns`` -> ``train`` -> ``eval``: a stage imports earlier stages and the
  robot side, never a later stage (``eval`` may import ``train``; ``train`` must
  not import ``eval``); what two stages share lives on the robot side (the error
  metrics in :mod:`stereohead.model.metrics`, the distance band in
  :mod:`stereohead.distance`);
* the robot side, every module of ``stereohead/`` but the pattern builder
  (``stereohead.patterns``), the pattern format's writer
  (``stereohead.data.patterns``) and the command line, imports no stage and no
  pattern writing, so that a program that only estimates never loads Mitsuba or
  the trainer;
* the command line (``stereohead.cli``) may import anything: it dispatches to
  both sides, and imports a command's group only when that command runs
  (``test_a_command_imports_only_its_own_group``).
"""

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

import stereohead
from stereohead.toml import tomllib

#: The stages in the order data flows through them; heads and scenes are both inputs of render.
STAGE_ORDER = {"heads": 0, "scenes": 0, "render": 1, "patterns": 2, "train": 3, "eval": 4}
DATA_SIDE = tuple(f"stereohead.{s}" for s in STAGE_ORDER) + ("stereohead.data.patterns",)
ROOT = Path(__file__).resolve().parents[1]


def _layout():
    """benchmarks/layout.py, which reads the source's modules and imports and writes docs/layout.md from them."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "layout.py"
    spec = importlib.util.spec_from_file_location("layout", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _import_graph() -> dict[str, set[str]]:
    layout = _layout()
    return layout.module_imports(layout.module_files())


def test_the_layout_page_is_what_the_code_gives_now():
    layout = _layout()
    files = layout.module_files()
    page = (layout.ROOT / "docs" / "layout.md").read_text()
    assert page == layout.layout_markdown(files), "docs/layout.md is stale: run python benchmarks/layout.py"
    for module in files:  # every module has its row (a package, its section)
        leaf = module.rsplit(".", 1)[-1]
        assert f"| `{leaf}` |" in page or f"(`{module}`)" in page or f"`{module.replace('.', '/')}/`" in page


def test_every_public_name_resolves_and_is_listed_in_the_api_page():
    text = (Path(__file__).parents[1] / "docs" / "api.md").read_text()
    for name in stereohead.__all__:
        assert getattr(stereohead, name) is not None
        assert f"`{name}`" in text, f"{name} is public but docs/api.md does not list it"
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        stereohead.not_a_name


def test_imports_are_absolute_and_form_no_circle():
    graph = _import_graph()
    relative = sorted(t for targets in graph.values() for t in targets if t.startswith("relative"))
    assert not relative
    # depth-first search for a back edge
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                raise AssertionError("import circle: " + " -> ".join(path[path.index(t):] + [t]))
            if t in graph and t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def _stage(module: str) -> str | None:
    """The stage a module belongs to (``stereohead.train.core`` -> ``train``), None off the stages."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in STAGE_ORDER else None


def test_stages_import_only_earlier_stages():
    graph = _import_graph()
    assert {_stage(m) for m in graph} >= set(STAGE_ORDER), "a stage folder has no modules in the graph"
    backwards = sorted(f"{m} imports {t}" for m, targets in graph.items() for t in targets
                       if _stage(m) and _stage(t) not in (None, _stage(m))
                       and STAGE_ORDER[_stage(t)] >= STAGE_ORDER[_stage(m)])
    assert not backwards


def test_every_package_folder_is_installed():
    """A folder of modules that pyproject.toml does not list would be missing from an installed copy."""
    layout = _layout()
    with open(layout.ROOT / "pyproject.toml", "rb") as f:
        listed = set(tomllib.load(f)["tool"]["setuptools"]["packages"])
    packages = {m for m, f in layout.module_files().items() if f.name == "__init__.py"}
    assert packages == listed


def test_robot_side_never_imports_the_data_side():
    """No module of stereohead/ outside the pattern builder and the CLI imports a stage folder."""
    graph = _import_graph()
    robot = [m for m in graph if m.startswith("stereohead.") and not m.startswith(DATA_SIDE)
             and not m.startswith("stereohead.cli") and m != "stereohead"]
    assert robot
    for m in robot:
        bad = sorted(t for t in graph[m] if t.startswith(DATA_SIDE))
        assert not bad, f"{m} imports {bad}"


def test_every_init_is_its_packages_docstring_and_re_exports_nothing():
    """One ``__init__`` style: the package's docstring, naming each of its modules, and no re-exports.

    A name is imported from the module that defines it; the one table of re-exports is
    ``stereohead``'s own (lazy, so that ``import stereohead`` stays light). An ``__init__``
    may hold code of the package's own (the command line's ``main``, the detector registry).
    """
    layout = _layout()
    files = layout.module_files()
    inits = {m: f for m, f in files.items() if f.name == "__init__.py" and m != "stereohead"}
    assert {"stereohead.cli", "stereohead.heads", "stereohead.frontend.detect", "stereohead.train"} <= set(inits)
    for package, f in inits.items():
        tree = ast.parse(f.read_text())
        doc = ast.get_docstring(tree) or ""
        children = [m.rsplit(".", 1)[1] for m in files if m.rsplit(".", 1)[0] == package]
        unnamed = [c for c in children if not c.startswith("_") and f"{package}.{c}" not in doc]
        assert not unnamed, f"{package}'s docstring does not name {unnamed}"
        imported = {a.asname or a.name for node in tree.body if isinstance(node, (ast.Import, ast.ImportFrom))
                    for a in node.names}
        exported = {elt.value for node in tree.body if isinstance(node, ast.Assign)
                    and any(getattr(t, "id", None) == "__all__" for t in node.targets)
                    for elt in node.value.elts}
        assert not exported & imported, f"{package} re-exports {sorted(exported & imported)}"
        defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        assert "__getattr__" not in defined and "__getattr__" not in imported, f"{package} has a lazy table"


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_import_stereohead_is_light():
    loaded = _run("import sys, stereohead; print(' '.join(sorted(sys.modules)))").split()
    for heavy in ("cv2", "torch", "mitsuba", "numpy", "stereohead.runtime"):
        assert heavy not in loaded
    # the estimator needs the manifest's file name, not the dataset machinery (zip codec, package versions)
    loaded = _run("import sys, stereohead.runtime.estimator; print(' '.join(sorted(sys.modules)))").split()
    assert "stereohead.runtime.estimator" in loaded and "stereohead.data.files" in loaded
    for heavy in ("zipfile", "importlib.metadata", "stereohead.data.storage", "stereohead.data.shards"):
        assert heavy not in loaded


def test_estimating_a_pair_loads_no_rendering_training_or_pattern_writing(model_dir):
    code = f"""
import sys
import numpy as np
from stereohead import Estimator, StereoRig
rig = StereoRig.from_fov(160, 120, 58.0, 0.09)
rng = np.random.default_rng(0)
left = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
right = np.roll(left, -4, axis=1)
est = Estimator.load({str(model_dir)!r}, rig, backend="onnx")
result = est.process(left, right)
print(' '.join(sorted(m for m in sys.modules if m.startswith('stereohead') or m in ('mitsuba', 'drjit'))))
"""
    loaded = _run(code).split()
    assert "stereohead.runtime.estimator" in loaded and "stereohead.frontend.pipeline" in loaded
    offending = [m for m in loaded if m.startswith(DATA_SIDE) or m in ("mitsuba", "drjit")]
    assert not offending


def _pipeline_modules() -> list[str]:
    """Import names of the packages of the ``pipeline`` extra (the rendering and training side)."""
    import re

    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["pipeline"]
    names = [re.match(r"[A-Za-z0-9_.-]+", requirement).group(0) for requirement in extra]
    return [{"colour-science": "colour"}.get(name, name) for name in names]


def test_the_estimator_and_its_command_run_without_the_pipeline_extra(model_dir, tmp_path):
    blocked = _pipeline_modules()
    assert {"mitsuba", "drjit", "scipy", "matplotlib"} <= set(blocked)
    core = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert not [r for r in core if r.split(">")[0].split("=")[0] in blocked]
    code = f"""
import importlib.abc, sys
import numpy as np

class Blocked(importlib.abc.MetaPathFinder):  # as if `pip install stereohead` had left them out
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}} (not installed)")
        return None

sys.meta_path.insert(0, Blocked())
from stereohead import Estimator, StereoRig
from stereohead.cli import main
rig = StereoRig.from_fov(160, 120, 58.0, 0.09)
rng = np.random.default_rng(0)
left = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
est = Estimator.load({str(model_dir)!r}, rig, backend="onnx")
est.process(left, np.roll(left, -4, axis=1))
from stereohead.camera.rigfile import save_rig
save_rig({str(tmp_path / "rig.json")!r}, rig)
import cv2
cv2.imwrite({str(tmp_path / "l.png")!r}, left)
cv2.imwrite({str(tmp_path / "r.png")!r}, np.roll(left, -4, axis=1))
code = main(["estimate", "--left", {str(tmp_path / "l.png")!r}, "--right", {str(tmp_path / "r.png")!r},
             "--rig", {str(tmp_path / "rig.json")!r}, "--model", {str(model_dir)!r}, "--out",
             {str(tmp_path / "poses.csv")!r}, "--quiet"])
print("exit", code)
"""
    assert _run(code).split()[-2:] == ["exit", "0"]
    assert (tmp_path / "poses.csv").read_text().count("\n") == 2  # the header and the one frame


def test_a_command_imports_only_its_own_group():
    code = """
import sys
from stereohead.cli import main
try:
    main(["render", "--help"])
except SystemExit:
    pass
print(' '.join(sorted(sys.modules)))
"""
    loaded = _run(code).split()
    assert "stereohead.cli.render" in loaded
    for other in ("stereohead.cli.estimate", "stereohead.cli.train", "stereohead.runtime.estimator", "torch"):
        assert other not in loaded


def test_every_command_is_listed_and_has_help():
    out = subprocess.run([sys.executable, "-m", "stereohead.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    from stereohead.cli import COMMANDS

    for command in COMMANDS:
        assert command in out.stdout
