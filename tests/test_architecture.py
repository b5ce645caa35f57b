"""The shape of the house (docs/architecture.md), checked on the source itself.

* the import graph of ``gst_filters`` and ``runner`` has no cycles;
* arrows point one way: the kernel rooms (geometry, transfer, bodies,
  patterns, drape) import neither pymeshlab nor click nor anything above
  them (io, dataset, evaluation, the filters, the runner), and among
  themselves only downwards;
* the kernel rooms do no file I/O;
* a function-local import is for an optional or heavy dependency only;
* no function is much longer than 80 lines.
"""

from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("gst_filters", "runner")
#: each kernel room and the rooms it may import (besides gst_filters.errors
#: and gst_filters.settings, which every room may use)
KERNELS = {
    "geometry": set(),
    "transfer": {"geometry"},
    "bodies": {"geometry"},
    "drape": {"geometry"},
    "patterns": {"geometry", "bodies", "drape"},
    "poses": {"geometry", "bodies", "drape"},
}
SHARED = {"gst_filters.errors", "gst_filters.settings"}
#: third-party modules a kernel room must not import
KERNEL_FORBIDDEN = ("pymeshlab", "click", "plyfile")
#: calls that read or write files
FILE_CALLS = {
    ("", "open"),
    ("np", "load"),
    ("np", "save"),
    ("np", "savez"),
    ("np", "savez_compressed"),
    ("np", "loadtxt"),
    ("np", "savetxt"),
    ("np", "fromfile"),
    ("json", "load"),
    ("json", "dump"),
    ("os", "replace"),
    ("os", "rename"),
    ("os", "remove"),
    ("os", "unlink"),
    ("os", "makedirs"),
    ("os", "mkdir"),
    ("pickle", "load"),
    ("pickle", "dump"),
}
FILE_METHODS = {"write_text", "write_bytes", "read_text", "read_bytes", "mkdir", "unlink", "rename"}
FILE_MODULES = ("shutil", "tempfile", "pathlib")
#: the one reader of a kernel room's own package data (not user input)
PACKAGE_DATA_READERS = {
    ("gst_filters/patterns/library.py", "_load_styles"),
    ("gst_filters/poses/library.py", "_load_motions"),
}
#: what a function may import locally: the optional extras (anny, torch,
#: matplotlib and the Pillow it brings, dask, scikit-sparse, newton/warp), the packages that take
#: about half a second or more to import (numba 0.7 s, open3d 1.2 s,
#: pymeshlab 0.4 s: a command that does not need them does not wait for
#: them), ctypes (BLAS threads), and the filter plug-in loader
LOCAL_IMPORTS_OK = (
    "anny",
    "torch",
    "matplotlib",
    "PIL",
    "dask",
    "distributed",
    "sksparse",
    "newton",
    "warp",
    "numba",
    "open3d",
    "pymeshlab",
    "ctypes",
    "gst_filters.filters",
)
MAX_FUNCTION_LINES = 90


def _modules():
    out = {}
    for pkg in PACKAGES:
        for d, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in files:
                if f.endswith(".py"):
                    path = os.path.join(d, f)
                    rel = os.path.relpath(path, ROOT)
                    name = rel[:-3].replace(os.sep, ".")
                    is_pkg = name.endswith(".__init__")
                    out[name[:-9] if is_pkg else name] = (rel, is_pkg, ast.parse(open(path).read()))
    return out


MODULES = _modules()


def _target(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(tree, mod, is_pkg):
    """``(target module, node, enclosing function or None)`` of every import."""
    out = []

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            f = child if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else func
            if isinstance(child, ast.Import):
                out.extend((a.name, child, func) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = _target(mod, is_pkg, child)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    out.append((sub if sub in MODULES else base, child, func))
            visit(child, f)

    visit(tree, None)
    return out


def _internal_edges():
    edges = {}
    for mod, (_, is_pkg, tree) in MODULES.items():
        for target, _, _ in _imports(tree, mod, is_pkg):
            if target in MODULES and target != mod and not MODULES[target][1]:
                # (packages' __init__ modules are entry points, not rooms)
                if mod == "gst_filters.registry" and target.startswith("gst_filters.filters"):
                    continue  # the plug-in loading of the filter modules
                edges.setdefault(mod, set()).add(target)
    return edges


def test_no_import_cycles():
    edges = _internal_edges()
    state, stack, cycles = {}, [], []

    def dfs(v):
        state[v] = 1
        stack.append(v)
        for w in sorted(edges.get(v, ())):
            if state.get(w) == 1:
                cycles.append(stack[stack.index(w) :] + [w])
            elif w not in state:
                dfs(w)
        stack.pop()
        state[v] = 2

    for v in sorted(edges):
        if v not in state:
            dfs(v)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def _room(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "gst_filters" and parts[1] in KERNELS else None


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if _room(m)))
def test_kernel_rooms_import_only_downwards(mod):
    rel, is_pkg, tree = MODULES[mod]
    room = _room(mod)
    bad = []
    for target, _, _ in _imports(tree, mod, is_pkg):
        top = target.split(".")[0]
        if top in KERNEL_FORBIDDEN or top == "runner":
            bad.append(target)
        elif top == "gst_filters" and target not in SHARED and target != "gst_filters":
            other = _room(target)
            if other is None or (other != room and other not in KERNELS[room]):
                bad.append(target)
    assert not bad, f"{rel} imports " + ", ".join(sorted(set(bad)))


def _file_io(tree):
    found = []

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            f = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else func
            if isinstance(child, ast.Call):
                fn = child.func
                if isinstance(fn, ast.Name) and ("", fn.id) in FILE_CALLS:
                    found.append((f, fn.id, child.lineno))
                elif isinstance(fn, ast.Attribute):
                    base = fn.value.id if isinstance(fn.value, ast.Name) else ""
                    if (base, fn.attr) in FILE_CALLS or base in FILE_MODULES or fn.attr in FILE_METHODS:
                        found.append((f, f"{base}.{fn.attr}", child.lineno))
            visit(child, f)

    visit(tree, None)
    return found


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if _room(m)))
def test_kernel_rooms_do_no_file_io(mod):
    rel, _, tree = MODULES[mod]
    found = [(f, what, line) for f, what, line in _file_io(tree) if (rel, f) not in PACKAGE_DATA_READERS]
    assert not found, f"{rel}: file I/O in " + ", ".join(f"{f}() line {n}: {w}" for f, w, n in found)
    for target, _, _ in _imports(tree, mod, MODULES[mod][1]):
        assert target.split(".")[0] not in FILE_MODULES, f"{rel} imports {target}"


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_function_local_imports_are_for_optional_or_heavy_dependencies(mod):
    rel, is_pkg, tree = MODULES[mod]
    bad = sorted(
        {
            target
            for target, _, func in _imports(tree, mod, is_pkg)
            if func is not None and not target.startswith(LOCAL_IMPORTS_OK)
        }
    )
    assert not bad, f"{rel}: function-local imports of " + ", ".join(bad)


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_functions_are_short(mod):
    rel, _, tree = MODULES[mod]
    long = [
        (n.name, n.end_lineno - n.lineno + 1)
        for n in ast.walk(tree)
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, f"{rel}: " + ", ".join(f"{name} ({n} lines)" for name, n in long)


def test_the_checks_see_the_code():
    # (not vacuous: the graph holds the modules and the arrows it should)
    edges = _internal_edges()
    assert "gst_filters.transfer.garment" in MODULES and "runner.cli" in MODULES
    assert "gst_filters.transfer.solver" in edges["gst_filters.transfer.garment"]
    assert any(t.startswith("gst_filters.io") for t in edges["gst_filters.filters.apply_garment_style_transfer"])
    assert _file_io(ast.parse("def f(p):\n    open(p).read()\n    np.save(p, 1)\n")) == [
        ("f", "open", 2),
        ("f", "np.save", 3),
    ]
