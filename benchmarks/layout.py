"""The package's layout from its source: docs/layout.md (every module, grouped by package) and docs/layout.png.

Usage::

    python benchmarks/layout.py            # writes docs/layout.md and docs/layout.png

The page lists every module with the first line of its docstring, package by
package, so that it cannot go stale: ``tests/test_package.py`` checks that the
committed page is what this writes now. The figure is read from the imports
(every import, also those inside functions), so it shows what the code does.
Left: the robot side (``stereohead/``); right: the data side (the pattern builder
and the stage folders). An arrow A -> B: a module of A imports one of B. The
tests read the import graph through :func:`module_files` and
:func:`module_imports` too.
"""

from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

from stereohead.toml import tomllib

#: The checkout: pyproject.toml and the package folders.
ROOT = Path(__file__).resolve().parents[1]

#: folder -> (x, y) in the figure; the top-level modules at the bottom, everything leans on them
PLACES = {
    "cli": (1.95, 5.15),
    "live": (0.0, 4.1), "runtime": (1.0, 4.1),
    "camera": (0.0, 2.9), "model": (1.0, 2.9), "frontend": (0.5, 1.75),
    "data": (1.6, 0.9), "conventions": (0.5, 0.0),
    "eval": (2.35, 4.1), "train": (3.3, 4.1), "patterns": (2.35, 2.9), "render": (3.3, 2.9),
    "scenes": (2.85, 1.75), "heads": (3.3, 0.9),
}

#: The data side's package inside stereohead/ (the pattern builder); the stage folders are the others.
DATA_SIDE_IN_PACKAGE = ("stereohead.patterns",)
#: The order of the page's sections; a package not named here follows, by name.
ORDER = ("stereohead", "stereohead.frontend", "stereohead.frontend.detect", "stereohead.model", "stereohead.runtime",
         "stereohead.camera", "stereohead.live", "stereohead.data", "stereohead.cli",
         "stereohead.patterns", "stereohead.heads", "stereohead.scenes", "stereohead.render", "stereohead.train",
         "stereohead.eval")

INTRO = """\
# Layout

<!-- Written by `python benchmarks/layout.py` from the code: edit the docstrings, not this page. -->

One import package, `stereohead`. What runs on the robot lives in `stereohead/`,
grouped by idea; the design's pipeline stages are folders at the root, installed
as subpackages (`heads/` is `stereohead.heads`, and so on: `package-dir` in
pyproject.toml). The stages run one way, `heads` and `scenes` -> `render` ->
`patterns` -> `train` -> `eval`, and the robot side never imports the data side
(both read from the source by `tests/test_package.py`), so a program that only
estimates poses never loads Mitsuba, the trainer or the pattern builder. The names
a program imports are available from `stereohead` itself ([API](api.md)); a
subpackage's `__init__` names its modules and re-exports nothing.

![folders, their modules, and who imports whom](layout.png)

`python benchmarks/layout.py` writes this page and the figure from the source: the
lists below from each module's docstring, the figure from every import (also those
inside functions; an arrow A -> B means a module of A imports one of B).
`tests/test_package.py` checks that this page is what it writes now.
"""


def folder_of(module: str) -> str:
    """The layout folder of a module name: a subpackage of stereohead, a stage, or the top-level modules."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in PLACES else "conventions"


def package_folders(root: Path = ROOT) -> dict[str, Path]:
    """Top package name -> its folder, as pyproject.toml's ``[tool.setuptools.package-dir]`` installs them.

    Read from the project file rather than by importing the packages, so that
    nothing of the package runs (the stage folders at the root are installed as
    ``stereohead.heads`` and so on).
    """
    with open(root / "pyproject.toml", "rb") as f:
        folders = tomllib.load(f)["tool"]["setuptools"]["package-dir"]
    return {package: root / folder for package, folder in folders.items()}


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Module name -> source file, for stereohead/ and the stage folders, sorted by name."""
    found = {}
    for package, folder in package_folders(root).items():
        for f in folder.rglob("*.py"):
            parts = f.relative_to(folder).with_suffix("").parts
            found[".".join([package, *parts]).removesuffix(".__init__")] = f
    return dict(sorted(found.items()))


def module_imports(files: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere in its code (also inside functions).

    ``from PACKAGE import SUBMODULE`` counts as importing the submodule; a relative
    import shows as ``"relative import in MODULE"`` (the package has none).
    """
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, f in files.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                graph[module].add(f"relative import in {module}")
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("stereohead"):
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    graph[module].add(sub if sub in files else node.module)
            elif isinstance(node, ast.Import):
                graph[module].update(a.name for a in node.names if a.name in files)
    return graph


def folder_edges(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    """(importer folder, imported folder) pairs of a module import graph, self-imports left out."""
    return {(folder_of(m), folder_of(t)) for m, targets in graph.items() for t in targets
            if t.startswith("stereohead") and folder_of(t) != folder_of(m)}


def _markdown(text: str) -> str:
    """A docstring line's reST roles and literals as Markdown, fit for a table cell."""
    text = re.sub(r":[a-z]+:`~([^`]+)`", lambda m: f"`{m.group(1).rsplit('.', 1)[-1]}`", text)
    text = re.sub(r":[a-z]+:`([^`]+)`", r"`\1`", text)
    return text.replace("``", "`").replace("|", "\\|")


def summary(path: Path) -> str:
    """The first line of a module's docstring (ruff's D100 makes every module have one)."""
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    return _markdown(doc.strip().splitlines()[0] if doc.strip() else "")


def layout_markdown(files: dict[str, Path], root: Path = ROOT) -> str:
    """docs/layout.md: per package, a table of its modules and the first lines of their docstrings.

    Parameters
    ----------
    files : dict of str to Path
        :func:`module_files`.
    root : Path
        The checkout, whose stage folders sit beside ``stereohead/``.
    """
    packages = [m for m, f in files.items() if f.name == "__init__.py"]
    order = [p for p in ORDER if p in packages] + sorted(set(packages) - set(ORDER))
    # the stage folders sit at the root of the checkout, beside stereohead/
    stages = {p for p in packages if files[p].parent.parent == root and files[p].parent.name != "stereohead"}
    data_roots = (*sorted(stages), *DATA_SIDE_IN_PACKAGE)
    data_side = {p for p in packages if p in data_roots or p.startswith(tuple(f"{r}." for r in data_roots))}
    lines = [INTRO]
    for side, members in (("## The robot side: `stereohead/`", [p for p in order if p not in data_side]),
                          ("## The data side: the pattern builder and the stage folders",
                           [p for p in order if p in data_side])):
        lines += [side, ""]
        for package in members:
            folder = files[package].parent.relative_to(root).as_posix()
            named = f" (`{package}`)" if package in stages else ""
            lines += [f"### `{folder}/`{named}", "", summary(files[package]), "",
                      "| Module | What it holds |", "|---|---|"]
            for module, f in files.items():  # the modules; a subpackage has a section of its own
                if module.rsplit(".", 1)[0] == package and f.name != "__init__.py":
                    lines.append(f"| `{module.rsplit('.', 1)[1]}` | {summary(f)} |")
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def draw(files: dict[str, Path], edges: set[tuple[str, str]], out: Path) -> None:
    """Boxes of folders with their modules, arrows for imports."""
    # here, not at the top: the tests read the import graph of this module without drawing
    from matplotlib.figure import Figure

    members: dict[str, list[str]] = {}
    for module in files:
        leaf = module.split(".")[-1]
        if leaf not in ("__init__", "__main__", "_lazy") and module.count(".") >= 1:
            members.setdefault(folder_of(module), []).append(leaf)
    fig = Figure(figsize=(13, 9.5))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-0.55, 3.85)
    ax.set_ylim(-0.5, 5.8)
    ax.axis("off")
    ax.axvline(1.95, color="0.7", ls="--", lw=1)
    ax.text(0.5, 5.62, "robot side: stereohead/ (never imports the data side)", ha="center", fontsize=11)
    ax.text(2.85, 5.62, "data side: pattern builder and stage folders", ha="center", fontsize=11)
    for a, b in sorted(edges):
        (x0, y0), (x1, y1) = PLACES[a], PLACES[b]
        # the command line dispatches to both sides; any other robot -> data arrow is a fault, in red
        colour = "0.8" if a == "cli" else "tab:red" if PLACES[a][0] < 1.95 <= PLACES[b][0] else "0.45"
        ax.annotate("", xy=(x1, y1 + 0.25), xytext=(x0, y0 - 0.25),
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 0.9, "shrinkA": 4, "shrinkB": 4,
                                "connectionstyle": "arc3,rad=0.08"})
    for name, (x, y) in PLACES.items():
        names = sorted(set(members.get(name, [])) - {name})
        label = "stereohead/ (its top-level modules)" if name == "conventions" else f"{name}/"
        lines = [", ".join(names[i:i + 4]) for i in range(0, len(names), 4)]
        ax.text(x, y, label + ("\n" + "\n".join(lines) if lines else ""), ha="center", va="center", fontsize=8.5,
                bbox={"boxstyle": "round,pad=0.4",
                      "fc": "#eeeeee" if name == "cli" else "#eef3fb" if x < 1.95 else "#fbf3e6", "ec": "0.4"})
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> None:
    """Write the layout page and figure."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--md", default=str(ROOT / "docs" / "layout.md"), help="Markdown page (default docs/layout.md)")
    ap.add_argument("--png", default=str(ROOT / "docs" / "layout.png"), help="PNG figure (default docs/layout.png)")
    args = ap.parse_args(argv)
    files = module_files()
    Path(args.md).write_text(layout_markdown(files))
    edges = folder_edges(module_imports(files))
    crossing = sorted((a, b) for a, b in edges if PLACES[a][0] < 1.95 <= PLACES[b][0] and a != "cli")
    draw(files, edges, Path(args.png))
    print(f"{args.md}, {args.png}: {len(files)} modules, {len(edges)} folder imports; robot side -> data side: "
          f"{crossing or 'none'} (the cli dispatches to both)")


if __name__ == "__main__":
    main()
