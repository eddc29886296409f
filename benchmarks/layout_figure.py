"""The package's layout as one PNG: its folders, their modules, and which folder imports which.

Usage::

    python benchmarks/layout_figure.py --out docs/layout.png

Read from the source (every import, also those inside functions), so the figure
shows what the code does. Left: the robot side (``stereohead/``); right: the data
side (the pattern builder and the stage folders). An arrow A -> B: a module of A
imports one of B.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

from stereohead.toml import tomllib

#: The checkout: pyproject.toml and the package folders.
ROOT = Path(__file__).resolve().parents[1]

#: folder -> (x, y) in the figure; the conventions at the bottom, everything leans on them
PLACES = {
    "cli": (1.95, 5.15),
    "live": (0.0, 4.1), "runtime": (1.0, 4.1),
    "camera": (0.0, 2.9), "model": (1.0, 2.9), "frontend": (0.5, 1.75),
    "data": (1.6, 0.9), "conventions": (0.5, 0.0),
    "eval": (2.35, 4.1), "train": (3.3, 4.1), "patterns": (2.35, 2.9), "render": (3.3, 2.9),
    "scenes": (2.85, 1.75), "heads": (3.3, 0.9),
}

#: The modules directly in stereohead/: the conventions and the distance band every command checks alike.
CONVENTIONS = ("pose", "rig", "distance")


def folder_of(module: str) -> str:
    """The layout folder of a module name: a subpackage of stereohead, a stage, or the conventions."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in (*CONVENTIONS, "_lazy", "toml", "errors"):
        return "conventions"
    return parts[1]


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


def draw(files: dict[str, Path], edges: set[tuple[str, str]], out: Path) -> None:
    """Boxes of folders with their modules, arrows for imports."""
    # here, not at the top: the tests read the import graph of this module without drawing
    from matplotlib.figure import Figure

    members: dict[str, list[str]] = {}
    for module in files:
        leaf = module.split(".")[-1]
        if leaf not in ("__init__", "__main__", "_lazy", "toml", "errors") and module.count(".") >= 1:
            members.setdefault(folder_of(module), []).append(leaf)
    members["conventions"] = list(CONVENTIONS)
    fig = Figure(figsize=(13, 9.5))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-0.55, 3.85)
    ax.set_ylim(-0.5, 5.7)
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
        label = f"stereohead/ ({', '.join(CONVENTIONS)})" if name == "conventions" else f"{name}/"
        names = sorted(set(members.get(name, [])) - {name})
        lines = [", ".join(names[i:i + 4]) for i in range(0, len(names), 4)]
        ax.text(x, y, label + ("\n" + "\n".join(lines) if lines else ""), ha="center", va="center", fontsize=8.5,
                bbox={"boxstyle": "round,pad=0.4",
                      "fc": "#eeeeee" if name == "cli" else "#eef3fb" if x < 1.95 else "#fbf3e6", "ec": "0.4"})
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> None:
    """Write the layout figure."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/layout.png", help="PNG file (default docs/layout.png)")
    args = ap.parse_args(argv)
    files = module_files()
    edges = folder_edges(module_imports(files))
    crossing = sorted((a, b) for a, b in edges if PLACES[a][0] < 1.95 <= PLACES[b][0] and a != "cli")
    draw(files, edges, Path(args.out))
    print(f"{args.out}: {len(files)} modules, {len(edges)} folder imports; robot side -> data side: "
          f"{crossing or 'none'} (the cli dispatches to both)")


if __name__ == "__main__":
    main()
