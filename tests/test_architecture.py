"""The package's shape (ARCHITECTURE.md): layers whose imports only point down and form no cycle,
observation offsets only in the schema, no function longer than 80 lines but the listed kernels,
and every dissertation reference pointing at an anchor that exists."""

from __future__ import annotations

import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "uav_pursuit_env"

#: Layers from the bottom; a module may import its own layer and those below. ``world``
#: composes the simulation from a Scenario, so it sits above the parts, the configs and the filters.
LAYERS = [
    ("checks", "compiled"),
    ("sim",),
    ("scenarios",),
    ("estimation",),
    ("world",),
    ("control",),
    ("envs",),
    ("experiments",),
    ("", "reproduce"),  # the top-level facade and the `python -m` entry module
]

#: Compiled kernels longer than 80 lines whose split would cost speed (ARCHITECTURE.md lists them
#: with the measured cost).
LONG_KERNELS: set[str] = set()


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer(module: str) -> int:
    """Rank of the longest layer prefix matching ``module`` (``uav_pursuit_env.`` stripped)."""
    rel = module.removeprefix("uav_pursuit_env").removeprefix(".")
    best, rank = -1, None
    for r, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if rel == prefix or (prefix and rel.startswith(prefix + ".")):
                if len(prefix) > best:
                    best, rank = len(prefix), r
    assert rank is not None, f"module {module} belongs to no layer"
    return rank


def imports(module: str) -> set[str]:
    """Package modules ``module`` imports explicitly (module level or inside functions)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            names = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in MODULES else stem for a in node.names]
        else:
            continue
        found.update(n for n in names if n in MODULES and n != module)
    return found


GRAPH = {m: imports(m) for m in MODULES}


def test_imports_point_down_the_layers():
    upward = [f"{m} ({layer(m)}) imports {d} ({layer(d)})" for m, deps in GRAPH.items() for d in deps
              if layer(d) > layer(m)]
    assert not upward, "imports against the layers:\n" + "\n".join(upward)


def test_simulation_and_estimation_never_import_envs_control_or_baselines():
    for m, deps in GRAPH.items():
        rel = m.removeprefix("uav_pursuit_env.")
        if rel.startswith(("sim", "estimation")):
            bad = [d for d in deps if d.removeprefix("uav_pursuit_env.").startswith(("envs", "control", "experiments"))]
            assert not bad, f"{m} imports {bad}"
            source = MODULES[m].read_text()
            assert not re.search(r"^\s*(from|import) baselines", source, re.M), f"{m} imports baselines"


def test_there_is_no_import_cycle():
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                cycle = path[path.index(d):] + [d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        path.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


#: Names under which observation arrays and their blocks travel through the code.
OBSERVATION_NAMES = {"obs", "observation", "observations", "own_obs", "own_block", "tgt", "target_block", "nb"}


def literal_offsets(path: pathlib.Path) -> list[str]:
    """Multi-axis subscripts of observation arrays whose last index (the observation vector's) is
    a number or a slice with numeric bounds, e.g. ``obs[..., 11:14]``, as ``file:line: code``."""
    hits = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Subscript):
            continue
        value = node.value
        name = value.id if isinstance(value, ast.Name) else value.attr if isinstance(value, ast.Attribute) else None
        if name not in OBSERVATION_NAMES:
            continue
        if not isinstance(node.slice, ast.Tuple):
            continue  # obs[k]: an index over episodes or agents, not into the observation vector
        last = node.slice.elts[-1]
        bounds = [last] if not isinstance(last, ast.Slice) else [last.lower, last.upper]
        if any(isinstance(b, ast.Constant) and isinstance(b.value, int) for b in bounds) or (
                isinstance(last, ast.UnaryOp) and isinstance(last.operand, ast.Constant)):
            hits.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return hits


def test_no_numeric_observation_offset_outside_the_schema():
    files = [p for p in PACKAGE.rglob("*.py") if p.name != "observations.py"]
    files += list((ROOT / "baselines").glob("*.py")) + [ROOT / "train.py"]
    hits = [h for p in files for h in literal_offsets(p)]
    assert not hits, "observation offsets written as numbers (read them from sim/observations.py):\n" + "\n".join(hits)


def test_the_offset_check_finds_literals(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f(obs, tgt, layout):\n    return obs[..., 11:14], tgt[..., 0], obs[..., layout.own['offset']]\n")
    hits = literal_offsets(sample)
    assert len(hits) == 2 and "11:14" in hits[0] and "tgt[..., 0]" in hits[1]


def long_functions() -> list[tuple[str, str, int]]:
    found = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > 80:
                    found.append((str(path.relative_to(ROOT)), node.name, length))
    return found


def test_no_function_is_longer_than_80_lines_but_the_listed_kernels():
    extra = [f"{f}: {name} ({n} lines)" for f, name, n in long_functions() if name not in LONG_KERNELS]
    assert not extra, "functions over 80 lines:\n" + "\n".join(extra)


def test_dissertation_references_point_at_anchors():
    doc = (ROOT / "docs" / "dissertation.md").read_text()
    anchors = set(re.findall(r'<a id="([a-z0-9-]+)"></a>', doc))
    assert len(anchors) >= 20
    sources = list(PACKAGE.rglob("*.py")) + list((ROOT / "baselines").glob("*.py")) + [ROOT / "README.md",
                                                                                        ROOT / "ARCHITECTURE.md"]
    cited = {(p, a) for p in sources for a in re.findall(r"dissertation\.md#([a-z0-9-]+)", p.read_text())}
    assert len(cited) >= 20
    missing = sorted(f"{p.relative_to(ROOT)}: #{a}" for p, a in cited if a not in anchors)
    assert not missing, "references to anchors docs/dissertation.md does not have:\n" + "\n".join(missing)


def test_no_errata_citations_or_project_history_in_code():
    pattern = re.compile(r"\bERRATA\b|\bissue \d+\b|\bitem \d+\b", re.I)
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in PACKAGE.rglob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, "\n".join(hits)
