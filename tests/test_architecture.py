"""The shape of the source tree, checked on its text (ast only: nothing here imports the code).

Layers (the packages are the folders at the repository root; common is the shared base of
typed messages, the parameter registry and angle/frame helpers):

    sitl -> companion -> {estimator, mission} -> common

A package may import the packages below it (skipping a layer is allowed: sitl may use
estimator directly), never one above it or beside it: estimator and mission do not import
each other, neither imports companion or sitl, common imports none of them. companion never
imports sitl, not even by name in a string ("sitl.companion_sim:make_hardware" handed to
importlib is an import all the same).

What counts as an import of a module:
  - ``import a.b`` and ``from a.b import c`` anywhere (module level, inside functions, under
    ``if TYPE_CHECKING``), relative imports resolved against the importing module;
  - a string literal that is exactly a dotted module path of one of the packages, optionally
    with ``:attribute`` (``"sitl.companion_sim"``, ``"sitl.companion_sim:make_hardware"``,
    the literal head ``"sitl."`` of an f-string), and any string argument naming one of the
    packages given to ``importlib.import_module``, ``__import__``, ``importlib.util.find_spec``.
    Prose (docstrings, comments, messages with spaces) is not an import.

Sizes: no module over MAX_MODULE_LINES lines (outside MODULE_SIZE_ALLOWLIST, for modules that
are data tables), no function or method over MAX_FUNCTION_LINES lines from its ``def`` to its
last line.

Citations: every "docs/model.md section N" / "docs/clients.md section N" in the tree names a
section that exists, and nothing cites the pages outside the repository those two replace.

Each failure message lists every offender.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the layered packages, top to bottom
PACKAGES = ("sitl", "companion", "estimator", "mission", "common")

#: package -> the packages it may import (besides itself)
ALLOWED: dict[str, frozenset[str]] = {
    "sitl": frozenset({"companion", "estimator", "mission", "common"}),
    "companion": frozenset({"estimator", "mission", "common"}),
    "estimator": frozenset({"common"}),
    "mission": frozenset({"common"}),
    "common": frozenset(),
}

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80

#: module (dotted) -> why it may exceed MAX_MODULE_LINES. Only for modules that are data
#: tables (declarations, lookup tables), never for logic. Empty: the largest candidate, the
#: parameter table companion/params.py, is being split into per-package specs.
MODULE_SIZE_ALLOWLIST: dict[str, str] = {}

_PKG_RE = "|".join(PACKAGES)
#: a whole string that is a module path of one of our packages: "sitl.x.y", "sitl.x:fn",
#: "sitl:fn", or the head of an f-string "sitl." / "sitl.x."; a bare word ("sitl") is not
MODULE_STRING = re.compile(rf"^(?:{_PKG_RE})(?:(?:\.[A-Za-z_]\w*)+\.?(?::[A-Za-z_]\w*)?|\.|:[A-Za-z_]\w*)$")
IMPORT_FUNCS = {"import_module", "__import__", "find_spec", "import_string"}


@dataclass(frozen=True)
class Import:
    module: str  # the importing module, dotted
    path: str  # its file, relative to ROOT
    line: int
    target: str  # the imported module, dotted
    kind: str  # "import", "from", "string", "call"

    @property
    def src_pkg(self) -> str:
        return self.module.split(".")[0]

    @property
    def dst_pkg(self) -> str:
        return self.target.split(".")[0]

    def __str__(self) -> str:
        how = {"import": "", "from": "", "string": " (string)", "call": " (importlib)"}[self.kind]
        return f"{self.path}:{self.line}: {self.module} -> {self.target}{how}"


# --- the scanner ---------------------------------------------------------------------------
def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_files(root: Path = ROOT) -> list[Path]:
    out: list[Path] = []
    for pkg in PACKAGES:
        d = root / pkg
        if d.is_dir():
            out += sorted(p for p in d.rglob("*.py") if "__pycache__" not in p.parts)
    return out


def _resolve_relative(module: str, is_package: bool, level: int, name: str | None) -> str:
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    base = base[:len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([name] if name else []))


def _string_target(s: str) -> str | None:
    s = s.strip()
    if not MODULE_STRING.match(s):
        return None
    mod = s.split(":", 1)[0].rstrip(".")
    return mod if mod.split(".")[0] in PACKAGES else None


def imports_of(text: str, module: str, path: str = "<string>", is_package: bool = False) -> list[Import]:
    """Every import of one of PACKAGES in a module's source (see the module docstring)."""
    tree = ast.parse(text)
    out: list[Import] = []
    in_call: set[int] = set()  # string constants already counted as an importlib argument

    def add(line: int, target: str, kind: str) -> None:
        if target.split(".")[0] in PACKAGES:
            out.append(Import(module, path, line, target, kind))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                add(node.lineno, a.name, "import")
        elif isinstance(node, ast.ImportFrom):
            base = (_resolve_relative(module, is_package, node.level, node.module) if node.level
                    else node.module or "")
            add(node.lineno, base, "from")
        elif isinstance(node, ast.Call):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if fname in IMPORT_FUNCS and node.args:
                a0 = node.args[0]
                if isinstance(a0, ast.Constant) and isinstance(a0.value, str):
                    in_call.add(id(a0))
                    head = a0.value.strip().split(":", 1)[0].rstrip(".")
                    add(node.lineno, head, "call")
                elif isinstance(a0, ast.JoinedStr) and a0.values and isinstance(a0.values[0], ast.Constant):
                    in_call.add(id(a0.values[0]))
                    add(node.lineno, str(a0.values[0].value).split(":", 1)[0].rstrip("."), "call")
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in in_call:
            t = _string_target(node.value)
            if t:
                add(node.lineno, t, "string")
    return sorted(out, key=lambda i: (i.path, i.line, i.target))


def all_imports(root: Path = ROOT) -> list[Import]:
    out: list[Import] = []
    for p in source_files(root):
        out += imports_of(p.read_text(), module_name(p, root), str(p.relative_to(root)),
                          p.name == "__init__.py")
    return out


def layer_violations(imports: list[Import]) -> list[Import]:
    return [i for i in imports if i.dst_pkg != i.src_pkg and i.dst_pkg not in ALLOWED[i.src_pkg]]


def package_graph(imports: list[Import]) -> dict[str, dict[str, list[Import]]]:
    g: dict[str, dict[str, list[Import]]] = {}
    for i in imports:
        if i.src_pkg != i.dst_pkg:
            g.setdefault(i.src_pkg, {}).setdefault(i.dst_pkg, []).append(i)
    return g


def cycles(graph: dict[str, dict[str, list]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    n = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    nodes = set(graph) | {w for e in graph.values() for w in e}
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return sorted(out)


def long_functions(text: str, path: str, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int]]:
    """(path:line qualname, length) of every def longer than ``limit`` lines, nested ones included."""
    out: list[tuple[str, int]] = []

    def walk(node: ast.AST, prefix: str) -> None:
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                q = f"{prefix}{ch.name}"
                n = ch.end_lineno - ch.lineno + 1
                if n > limit:
                    out.append((f"{path}:{ch.lineno} {q}", n))
                walk(ch, q + ".")
            elif isinstance(ch, ast.ClassDef):
                walk(ch, f"{prefix}{ch.name}.")
            else:
                walk(ch, prefix)

    walk(ast.parse(text), "")
    return out


def _listing(title: str, lines: list[str]) -> str:
    return f"{title} ({len(lines)}):\n  " + "\n  ".join(lines)


# --- the scanner on known input (a broken scanner would pass everything) --------
def test_scanner_sees_every_form_of_import():
    src = '''
import sitl
import sitl.plant as p
from sitl.runner import run
from . import sibling
from ..drivers import nlink
import os, importlib
DEFAULT = "sitl.companion_sim:make_hardware"
ALSO = "sitl:make"
def f():
    from estimator.ekf import Estimator
    importlib.import_module("sitl.scenario")
    __import__("mission")
    importlib.import_module(f"sitl.{name}")
    return f"sitl.{name}:make_hardware"
PROSE = "the sitl.plant module, see sitl/ for more"
TOPIC = "/sitl/truth"
WORD = "sitl"
'''
    got = [(i.line, i.target, i.kind) for i in
           imports_of(src, "companion.mavlink.vehicle", "companion/mavlink/vehicle.py")]
    assert got == [
        (2, "sitl", "import"), (3, "sitl.plant", "import"), (4, "sitl.runner", "from"),
        (5, "companion.mavlink", "from"), (6, "companion.drivers", "from"),
        (8, "sitl.companion_sim", "string"), (9, "sitl", "string"),
        (11, "estimator.ekf", "from"), (12, "sitl.scenario", "call"), (13, "mission", "call"),
        (14, "sitl", "call"), (15, "sitl", "string"),
    ], got


def test_checker_finds_violations_and_cycles():
    imps = (imports_of("import companion.messages", "estimator.ekf")
            + imports_of("import mission.items\nX = 'sitl.plant'", "companion.app")
            + imports_of("import estimator", "mission.plan")
            + imports_of("import companion", "common.frames"))
    bad = {(i.module, i.target) for i in layer_violations(imps)}
    assert bad == {("estimator.ekf", "companion.messages"), ("companion.app", "sitl.plant"),
                   ("mission.plan", "estimator"), ("common.frames", "companion")}
    # common -> companion is a violation but no cycle: nothing here imports common
    assert cycles(package_graph(imps)) == [["companion", "estimator", "mission"]]
    assert cycles(package_graph(imports_of("import mission", "companion.app"))) == []


def test_function_lengths_count_from_def_to_last_line():
    def body(indent: str, n: int) -> str:
        return "".join(f"{indent}x{k} = {k}\n" for k in range(n))
    src = ("def ok():\n" + body("    ", 79)  # 80 lines: at the limit
           + "class C:\n    def long(self):\n" + body("        ", 79)
           + "        def inner():\n" + body("            ", 80))
    assert long_functions(src, "m.py") == [("m.py:82 C.long", 161), ("m.py:162 C.long.inner", 81)]


def test_the_tree_is_where_the_checks_look():
    files = {module_name(p) for p in source_files()}
    for m in ("companion.app", "estimator.ekf", "mission.items", "sitl.plant"):
        assert m in files, m
    assert set(ALLOWED) == set(PACKAGES)
    stale = [m for m in MODULE_SIZE_ALLOWLIST if m not in files]
    assert not stale, f"allowlisted modules that do not exist: {stale}"


# --- the checks on the tree -----------------------------------------------------------------
def test_companion_never_imports_sitl_not_even_by_string():
    bad = [str(i) for i in all_imports() if i.src_pkg == "companion" and i.dst_pkg == "sitl"]
    assert not bad, _listing("companion importing sitl", bad)


def test_packages_import_only_downwards():
    bad = [str(i) for i in layer_violations(all_imports())]
    assert not bad, _listing("imports against the layers sitl -> companion -> {estimator, mission} "
                             "-> common", bad)


def test_no_package_import_cycle():
    g = package_graph(all_imports())
    found = cycles(g)
    lines = []
    for comp in found:
        lines.append("cycle among " + ", ".join(comp) + ":")
        for a in comp:
            for b in comp:
                for i in g.get(a, {}).get(b, [])[:3]:
                    lines.append(f"    {i}")
                more = len(g.get(a, {}).get(b, [])) - 3
                if more > 0:
                    lines.append(f"    ... and {more} more {a} -> {b}")
    assert not found, _listing("package import cycles", lines)


def test_no_module_over_400_lines():
    bad = []
    for p in source_files():
        n = len(p.read_text().splitlines())
        if n > MAX_MODULE_LINES and module_name(p) not in MODULE_SIZE_ALLOWLIST:
            bad.append((n, f"{p.relative_to(ROOT)}: {n} lines"))
    bad.sort(reverse=True)
    assert not bad, _listing(f"modules over {MAX_MODULE_LINES} lines (not in MODULE_SIZE_ALLOWLIST)",
                             [b for _n, b in bad])


def test_size_allowlist_is_not_stale():
    """An allowlisted module that shrank back under the limit leaves the allowlist."""
    small = []
    for p in source_files():
        m = module_name(p)
        if m in MODULE_SIZE_ALLOWLIST and len(p.read_text().splitlines()) <= MAX_MODULE_LINES:
            small.append(m)
    assert not small, f"under {MAX_MODULE_LINES} lines, remove from MODULE_SIZE_ALLOWLIST: {small}"


def test_no_function_over_80_lines():
    bad = []
    for p in source_files():
        bad += long_functions(p.read_text(), str(p.relative_to(ROOT)))
    bad.sort(key=lambda b: -b[1])
    assert not bad, _listing(f"functions over {MAX_FUNCTION_LINES} lines",
                             [f"{where}: {n} lines" for where, n in bad])


# --- the documents the code cites -----------------------------------------------------------
#: where the project's own reference pages are, and how a citation of a section reads
DOCS = {"model": ROOT / "docs" / "model.md", "clients": ROOT / "docs" / "clients.md"}
CITATION = re.compile(r"\b(?:docs/)?(model|clients)\.md`?\)?,?\s+sections?\s+(\d+)(?:\s*-\s*(\d+))?")
#: citations of the pages outside the repository that docs/model.md and docs/clients.md replace
LEGACY_CITATION = re.compile(r"paper-model|paper model page|field-notes|field notes|shared/docs", re.I)
CITING_TREES = (*PACKAGES, "tests", "bench", "docs")


def cited_files() -> list[Path]:
    out = [ROOT / "README.md"] if (ROOT / "README.md").exists() else []
    for d in CITING_TREES:
        if (ROOT / d).is_dir():
            out += sorted(p for p in (ROOT / d).rglob("*") if p.suffix in (".py", ".md", ".toml")
                          and "__pycache__" not in p.parts and p != Path(__file__).resolve())
    return out


def doc_sections(path: Path) -> set[int]:
    return {int(m.group(1)) for m in re.finditer(r"^## (\d+)\.", path.read_text(), re.M)}


def test_every_cited_section_of_our_docs_exists():
    """"docs/model.md section 4" and "docs/clients.md sections 2-3" must name sections that
    exist (the pages keep the numbering of the ones they replace)."""
    sections = {k: doc_sections(p) for k, p in DOCS.items() if p.exists()}
    assert set(sections) == set(DOCS), f"missing: {set(DOCS) - set(sections)}"
    bad = []
    for p in cited_files():
        for k, line in enumerate(p.read_text().splitlines(), 1):
            for m in CITATION.finditer(line):
                lo = int(m.group(2))
                hi = int(m.group(3) or lo)
                missing = [n for n in range(lo, hi + 1) if n not in sections[m.group(1)]]
                if missing:
                    bad.append(f"{p.relative_to(ROOT)}:{k}: {m.group(0)!r}: no section {missing}")
    assert not bad, _listing("citations of sections that do not exist", bad)


def test_nothing_cites_pages_outside_the_repository():
    bad = []
    for p in cited_files():
        if p in DOCS.values():
            continue
        for k, line in enumerate(p.read_text().splitlines(), 1):
            if LEGACY_CITATION.search(line):
                bad.append(f"{p.relative_to(ROOT)}:{k}: {line.strip()[:100]}")
    assert not bad, _listing("citations of paper-model.md / field notes (use docs/model.md, "
                             "docs/clients.md, same section numbers)", bad)
