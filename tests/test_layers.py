"""Layers of sessile import downwards only, and no module imports a name private to another.

The layers, bottom to top, are :data:`LAYERS` (docs/architecture.md). A module may import
from its own layer and from the layers below it, never from one above: the commands and the
CLI are imported by nothing below them, io and the analysis never import reporting or viz.
A name starting with ``_`` is private to the module that defines it (a private module, like
``analysis/measures/_pairs.py``, to its package): a helper shared between modules is public
in the module that owns it. ``from .. import jit as _jit`` is fine, since the alias is the
importer's own business; what counts is the name in its home.

The scan reads every import statement of src/sessile, at module level or inside functions
(``if TYPE_CHECKING:`` imports too: they state a dependency), with :mod:`ast`; nothing is
imported. Run ``python tests/test_layers.py`` to print every offence, allowed or not.
"""
from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import sessile

PACKAGE = Path(sessile.__file__).resolve().parent

#: Bottom to top; each entry is the top-level names of sessile (modules or packages) in one
#: layer. checks sits above the engine because it judges what the engine measures (the
#: engine never imports it); calibrate sits above study because it runs its trials on the
#: study executor.
LAYERS: list[tuple[str, ...]] = [
    ("errors", "interrupts", "sources"), ("jit",), ("colony",), ("physics",), ("config",), ("engine",), ("checks",), ("io",),
    ("analysis",), ("simulation", "seeding", "stepper", "writers", "preflight"), ("reporting", "imaging"), ("viz",), ("study",), ("calibrate",),
    ("commands",), ("cli", "__main__"),
]

#: Offences that remain in files other changes are still fixing. The list must shrink to
#: empty: an entry that no longer occurs fails test_pending_offences_still_occur, so remove
#: it with the fix; never add one.
PENDING: frozenset[str] = frozenset()


@dataclass(frozen=True)
class Offence:
    """One import that breaks a rule; ``key`` leaves out the line so that edits elsewhere in
    the file do not change it."""

    key: str
    where: str  # path:line


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _modules(package: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, is a package) of every module under ``package``."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = [package.name, *path.relative_to(package).with_suffix("").parts]
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def _layer_index(layers) -> dict[str, int]:
    return {name: k for k, names in enumerate(layers) for name in names}


def _root_names(root_file: Path) -> dict[str, str | None]:
    """Names the package root provides: None for a name it defines itself, else the module
    that defines it (its ``from .x import y`` imports and its lazy ``_LAZY`` table)."""
    root = root_file.parent.name
    names: dict[str, str | None] = {}
    tree = ast.parse(root_file.read_text())
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            for alias in node.names:
                names[alias.asname or alias.name] = f"{root}.{node.module}"
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names[node.name] = None
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                if isinstance(target, ast.Name):
                    names.setdefault(target.id, None)
                    if target.id == "_LAZY" and isinstance(node.value, ast.Dict):
                        for k, v in zip(node.value.keys, node.value.values):
                            if isinstance(k, ast.Constant) and isinstance(v, ast.Tuple):
                                names[k.value] = v.elts[0].value
    return names


def _imports(name: str, path: Path, is_package: bool, modules: dict):
    """(line, module imported from, imported name or None) for each import of the package."""
    root = name.split(".")[0]
    here = name.split(".") if is_package else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == root:
                    yield node.lineno, alias.name, None
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != root:
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                yield (node.lineno, sub, None) if sub in modules else (node.lineno, target, alias.name)


def scan(package: Path = PACKAGE, layers=LAYERS) -> tuple[list[Offence], list[Offence], list[str]]:
    """(private imports, upward imports, modules in no layer) of the package at ``package``."""
    modules = _modules(package)
    root = package.name
    index = _layer_index(layers)
    root_names = _root_names(package / "__init__.py")
    unplaced = sorted(m for m in modules if m != root and m.split(".")[1] not in index)

    def layer_of(module: str) -> int | None:
        parts = module.split(".")
        return index.get(parts[1]) if len(parts) > 1 else None

    private, upward = [], []
    for name, (path, is_package) in modules.items():
        own = layer_of(name)
        for line, module, imported in _imports(name, path, is_package, modules):
            where = f"{path.relative_to(package.parent)}:{line}"
            shown = module if imported is None else f"{module}.{imported}"
            if imported is not None and _is_private(imported):
                private.append(Offence(f"private: {name} imports {shown}", where))
            parts = module.split(".")
            for k, part in enumerate(parts):
                owner = ".".join(parts[:k])
                if _is_private(part) and not name.startswith(owner + "."):
                    private.append(Offence(f"private: {name} imports {shown} (a module private to {owner})",
                                           where))
            home = module
            if module == root and imported is not None:
                home = root_names.get(imported) or root  # a root name of its own sits below every layer
            target = layer_of(home)
            if own is not None and target is not None and target > own:
                upward.append(Offence(f"upward: {name} ({layers[own][0]}) imports {home} ({layers[target][0]})",
                                      where))
    return private, upward, unplaced


def _unexpected(offences: list[Offence]) -> list[str]:
    return sorted(f"{o.where}: {o.key}" for o in offences if o.key not in PENDING)


def test_every_module_has_a_layer():
    assert scan()[2] == [], "place these modules in LAYERS (tests/test_layers.py, docs/architecture.md)"


def test_no_module_imports_a_name_private_to_another():
    assert _unexpected(scan()[0]) == []


def test_imports_go_downwards_only():
    assert _unexpected(scan()[1]) == []


def test_pending_offences_still_occur():
    private, upward, _ = scan()
    found = {o.key for o in private + upward}
    assert sorted(PENDING - found) == [], "fixed: remove these from PENDING"


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_the_scan_finds_each_kind_of_offence(tmp_path):
    """A small package with one import of each kind, allowed and not, and its verdicts."""
    pkg = _write(tmp_path / "pkg", {
        "__init__.py": "from .low import Thing\n__version__ = '1'\n_LAZY = {'Top': ('pkg.top', 'Top')}\n",
        "low.py": "Thing = 1\n_hidden = 2\n",
        "mid/__init__.py": "",
        "mid/_helpers.py": "def shared(): pass\n",
        "mid/a.py": ("from .. import low as _low\n"            # a private alias of a public module: fine
                     "from ..low import Thing as _Thing\n"     # a private alias of a public name: fine
                     "from ._helpers import shared\n"          # a private module inside its package: fine
                     "from .. import __version__, Thing\n"     # root names below every layer, or their home
                     "def f():\n"
                     "    from ..low import _hidden\n"         # private name, inside a function
                     "    from ..top import Top\n"             # upward, inside a function
                     "    from .. import Top as T\n"),         # upward through the root's lazy table
        "top.py": ("import pkg.mid._helpers\n"                 # a private module from outside its package
                   "from .mid import a\n"),                    # downward: fine
        "stray.py": "",
    })
    private, upward, unplaced = scan(pkg, [("low",), ("mid",), ("top",)])
    assert sorted(o.key for o in private) == [
        "private: pkg.mid.a imports pkg.low._hidden",
        "private: pkg.top imports pkg.mid._helpers (a module private to pkg.mid)",
    ]
    assert sorted(o.key for o in upward) == ["upward: pkg.mid.a (mid) imports pkg.top (top)"] * 2
    assert [o.where for o in private if "_hidden" in o.key] == ["pkg/mid/a.py:6"]
    assert unplaced == ["pkg.stray"]


if __name__ == "__main__":
    found_private, found_upward, found_unplaced = scan()
    for offence in found_private + found_upward:
        print(f"{offence.where}: {offence.key}{'  [PENDING]' if offence.key in PENDING else ''}")
    for module in found_unplaced:
        print(f"{module}: in no layer")
    sys.exit(1 if _unexpected(found_private + found_upward) or found_unplaced else 0)
