"""The import graph of cam-cosim: rooms, floors, arrows, and modules per folder.

A *room* is a module of the project's two packages, ``cam_cosim`` (``src/cam_cosim``) and
``cam_cosim_fmus`` (``fmus/``), package ``__init__`` files left out; an *arrow* is one
module importing another (distinct pairs, every import run at run time, at the top of a
module or inside a function; ``if TYPE_CHECKING:`` blocks left out); the *floor* of a
module is 1 plus the highest floor it imports (1: it imports no project module), and the
house has as many floors as its highest room. An arrow that closes a circle is reported.
Used by tests/test_layers.py; at a prompt, on this checkout or another::

    python tests/import_graph.py [ROOT] [--top-level] [--floors] [--json PATH]

(``--top-level`` counts only the imports at the top of a module.) docs/extending.md
quotes its figures from before and after the subpackages.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["PACKAGES", "Import", "Measure", "project_modules", "imports_of",
           "function_imports", "measure"]

#: The project's packages and their folders, relative to the repository.
PACKAGES = {"cam_cosim": Path("src/cam_cosim"), "cam_cosim_fmus": Path("fmus")}


@dataclass(frozen=True)
class Import:
    """One import of a project module by another."""

    importer: str
    imported: str
    line: int
    in_function: bool


def project_modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module of :data:`PACKAGES` (packages too)."""
    out = {}
    for package, rel in PACKAGES.items():
        folder = root / rel
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package] + parts)] = path
    return out


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def imports_of(name: str, path: Path, known: set[str]) -> list[Import]:
    """The run-time imports of project modules in one module, in source order."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: list[Import] = []

    def target(module: str) -> str | None:
        while module and module not in known:
            module = module.rpartition(".")[0]
        return module or None

    def add(module: str, node: ast.stmt, in_function: bool) -> None:
        hit = target(module)
        if hit is not None and hit != name:
            found.append(Import(name, hit, node.lineno, in_function))

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child):
                for sub in child.orelse:
                    visit(sub, in_function)
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    add(alias.name, child, in_function)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = ".".join(package[: len(package) - child.level + 1])
                    module = f"{base}.{child.module}" if child.module else base
                else:
                    module = child.module or ""
                for alias in child.names:
                    add(f"{module}.{alias.name}", child, in_function)
            visit(child, in_function or isinstance(child, (ast.FunctionDef,
                                                             ast.AsyncFunctionDef)))

    visit(tree, False)
    return found


def function_imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every import statement inside a function (any module: the
    standard library's, a third party's, ours)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    found = []
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    found += [(node.lineno, a.name) for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    found.append((node.lineno, "." * node.level + (node.module or "")))
    return sorted(set(found))


@dataclass
class Measure:
    """What :func:`measure` finds."""

    rooms: int
    floors: int
    arrows: int
    arrows_inside_functions: int
    cycles: list[list[str]]
    modules_per_folder: dict[str, int]
    imports_inside_functions: dict[str, list[tuple[int, str]]]
    floor: dict[str, int] = field(repr=False)
    imports: list[Import] = field(repr=False)

    def summary(self) -> dict:
        """The figures, as JSON data."""
        return {"rooms": self.rooms, "floors": self.floors, "arrows": self.arrows,
                "arrows_inside_functions": self.arrows_inside_functions,
                "cycles": self.cycles, "modules_per_folder": self.modules_per_folder,
                "imports_inside_functions": sum(map(len, self.imports_inside_functions.values()))}


def measure(root: Path, top_level_only: bool = False) -> Measure:
    """Rooms, floors and arrows of the checkout at ``root``."""
    modules = project_modules(root)
    known = set(modules)
    rooms = {m for m, p in modules.items() if p.name != "__init__.py"}
    imports = [i for m in sorted(rooms) for i in imports_of(m, modules[m], known)
               if i.imported in rooms and not (top_level_only and i.in_function)]
    arrows = {(i.importer, i.imported) for i in imports}
    inside = {(i.importer, i.imported) for i in imports if i.in_function} - {
        (i.importer, i.imported) for i in imports if not i.in_function}
    deps = {m: sorted({t for s, t in arrows if s == m}) for m in rooms}
    floor: dict[str, int] = {}
    cycles: list[list[str]] = []

    def level(m: str, stack: list[str]) -> int:
        if m in floor:
            return floor[m]
        if m in stack:
            cycles.append(stack[stack.index(m):] + [m])
            return 0
        floor[m] = 1 + max((level(d, stack + [m]) for d in deps[m]), default=0)
        return floor[m]

    for m in sorted(rooms):
        level(m, [])
    per_folder = Counter(modules[m].parent.relative_to(root).as_posix() for m in rooms)
    inner = {m: function_imports(modules[m]) for m in sorted(modules)}
    return Measure(imports_inside_functions={m: v for m, v in inner.items() if v},
                   rooms=len(rooms), floors=max(floor.values()), arrows=len(arrows),
                   arrows_inside_functions=len(inside), cycles=cycles,
                   modules_per_folder=dict(sorted(per_folder.items())),
                   floor=dict(sorted(floor.items(), key=lambda kv: (kv[1], kv[0]))),
                   imports=imports)


def main(argv=None) -> int:
    """Print the figures of a checkout (``--json PATH`` writes them too)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("root", nargs="?", default=str(Path(__file__).resolve().parents[1]))
    parser.add_argument("--top-level", action="store_true",
                        help="count only the imports at the top of a module")
    parser.add_argument("--floors", action="store_true", help="list every room's floor")
    parser.add_argument("--json", metavar="PATH", help="write the figures there as JSON")
    args = parser.parse_args(argv)
    result = measure(Path(args.root), args.top_level)
    summary = result.summary()
    if args.floors:
        summary["floor"] = result.floor
    text = json.dumps(summary, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
