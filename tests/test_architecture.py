"""The repository's shape (ARCHITECTURE.md): layers whose imports only point down and form no
cycle -- the package's, then the baselines', the benchmarks' and train.py's --, learners that never
import evaluation, observation offsets and scales only in the schema, observation modes compared
only as members of their enumerations, short functions, and every dissertation reference pointing
at an anchor that exists."""

from __future__ import annotations

import ast
import pathlib
import re

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "uav_pursuit_env"
BASELINES = ROOT / "baselines"
#: Every Python file of the repository the rules cover: the package, the baselines, the benchmarks, train.py.
SOURCES = sorted(PACKAGE.rglob("*.py")) + sorted(BASELINES.rglob("*.py")) + sorted(
    (ROOT / "benchmarks").glob("*.py")) + [ROOT / "train.py"]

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
    ("", "reproduce", "compile"),  # the top-level facade and the `python -m` entry modules
]
#: Above the package, from the bottom: the baselines' shared pieces, the learners (the registry and
#: one module per family), evaluation and the training driver, the benchmarks, the command line.
REPO_LAYERS = [
    ("baselines",),
    ("baselines.learners",),
    ("baselines.evaluate", "baselines.results", "baselines.training"),
    ("benchmarks",),
    ("train",),
]
#: Libraries of one learner family each: the shared baselines modules import none of them.
LEARNER_LIBRARIES = ("stable_baselines3", "sb3_contrib", "supersuit", "torchrl", "tensordict", "ray")

#: Compiled kernels longer than 80 lines whose split would cost speed (ARCHITECTURE.md lists them
#: with the measured cost).
LONG_KERNELS: set[str] = set()


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in SOURCES}


def _longest_prefix(name: str, layers: list[tuple[str, ...]]) -> int | None:
    best, rank = -1, None
    for r, prefixes in enumerate(layers):
        for prefix in prefixes:
            if name == prefix or (prefix and name.startswith(prefix + ".")):
                if len(prefix) > best:
                    best, rank = len(prefix), r
    return rank


def layer(module: str) -> int:
    """Rank of the longest layer prefix matching ``module``: the package's layers
    (``uav_pursuit_env.`` stripped), then :data:`REPO_LAYERS` above them."""
    if module == "uav_pursuit_env" or module.startswith("uav_pursuit_env."):
        rank = _longest_prefix(module.removeprefix("uav_pursuit_env").removeprefix("."), LAYERS)
    else:
        rank = _longest_prefix(module, REPO_LAYERS)
        rank = None if rank is None else len(LAYERS) + rank
    assert rank is not None, f"module {module} belongs to no layer"
    return rank


def imported_names(module: str, nodes) -> set[str]:
    """Every module name the import statements among ``nodes`` of ``module`` name (absolute)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            found.update(f"{stem}.{a.name}" if f"{stem}.{a.name}" in MODULES else stem for a in node.names)
    return found


def imports(module: str) -> set[str]:
    """Repository modules ``module`` imports explicitly (module level or inside functions)."""
    tree = ast.parse(MODULES[module].read_text())
    return {n for n in imported_names(module, ast.walk(tree)) if n in MODULES and n != module}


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


def test_learners_never_import_evaluation():
    evaluation = {"baselines.evaluate", "baselines.results", "baselines.training"}
    bad = {m: sorted(GRAPH[m] & evaluation) for m in GRAPH if m.startswith("baselines.learners")}
    assert not any(bad.values()), f"learner modules import evaluation: {bad}"


def module_level_imports(module: str) -> set[str]:
    """Names ``module`` imports when it is imported (its top-level statements, not function bodies)."""
    tree = ast.parse(MODULES[module].read_text())
    return imported_names(module, tree.body)


def test_the_shared_baselines_need_no_learner_library():
    shared = [m for m in MODULES if layer(m) == len(LAYERS)]
    assert "baselines.features" in shared and "baselines.episodes" in shared
    bad = {m: sorted(n for n in module_level_imports(m) if n.split(".")[0] in LEARNER_LIBRARIES) for m in shared}
    assert not any(bad.values()), f"shared baselines modules import a learner's library: {bad}"


def test_the_registry_imports_its_learners_only_when_asked():
    eager = sorted(n for n in module_level_imports("baselines.learners") if n.startswith("baselines.learners.")
                   or n.split(".")[0] in LEARNER_LIBRARIES)
    assert not eager, f"the learner registry imports {eager} when it is imported"
    direct = sorted(n for n in GRAPH["train"] if n.startswith("baselines.learners."))
    assert not direct, f"train.py reaches learners around the registry: {direct}"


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
    files = [p for p in SOURCES if p.name != "observations.py"]
    hits = [h for p in files for h in literal_offsets(p)]
    assert not hits, "observation offsets written as numbers (read them from sim/observations.py):\n" + "\n".join(hits)


def test_the_offset_check_finds_literals(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f(obs, tgt, layout):\n    return obs[..., 11:14], tgt[..., 0], obs[..., layout.own['offset']]\n")
    hits = literal_offsets(sample)
    assert len(hits) == 2 and "11:14" in hits[0] and "tgt[..., 0]" in hits[1]


def long_functions(paths, limit: int) -> list[tuple[str, str, int]]:
    found = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > limit:
                    found.append((str(path.relative_to(ROOT)), node.name, length))
    return found


def test_no_function_is_longer_than_80_lines_but_the_listed_kernels():
    extra = [f"{f}: {name} ({n} lines)" for f, name, n in long_functions(PACKAGE.rglob("*.py"), 80)
             if name not in LONG_KERNELS]
    assert not extra, "functions over 80 lines:\n" + "\n".join(extra)


def test_no_function_of_the_baselines_or_train_py_is_longer_than_60_lines():
    extra = [f"{f}: {name} ({n} lines)" for f, name, n in long_functions([*BASELINES.rglob("*.py"), ROOT / "train.py"], 60)]
    assert not extra, "functions over 60 lines:\n" + "\n".join(extra)
    assert len((ROOT / "train.py").read_text().splitlines()) < 300, "train.py is a thin command line: under 300 lines"


def test_dissertation_references_point_at_anchors():
    doc = (ROOT / "docs" / "dissertation.md").read_text()
    anchors = set(re.findall(r'<a id="([a-z0-9-]+)"></a>', doc))
    assert len(anchors) >= 20
    sources = SOURCES + [ROOT / "README.md", ROOT / "ARCHITECTURE.md", *(ROOT / "docs").rglob("*.md")]
    cited = {(p, a) for p in sources for a in re.findall(r"dissertation\.md#([a-z0-9-]+)", p.read_text())}
    assert len(cited) >= 20
    missing = sorted(f"{p.relative_to(ROOT)}: #{a}" for p, a in cited if a not in anchors)
    assert not missing, "references to anchors docs/dissertation.md does not have:\n" + "\n".join(missing)


def test_no_errata_citations_or_project_history_in_code():
    pattern = re.compile(r"\bERRATA\b|\bissue \d+\b|\bitem \d+\b", re.I)
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in PACKAGE.rglob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, "\n".join(hits)


#: Attributes holding a mode that is an enumeration (``checks.Choice``): observation mode, seeker
#: site, noise kinds, formation frame.
MODE_NAMES = {"obs_mode", "seeker", "gps", "formation_frame"}


def _mode_operand(node: ast.AST) -> bool:
    if isinstance(node, ast.Name):
        return node.id in MODE_NAMES
    if isinstance(node, ast.Attribute):
        return node.attr in MODE_NAMES
    return (isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant)
            and node.slice.value in MODE_NAMES)


def _string_operand(node: ast.AST) -> bool:
    if isinstance(node, ast.Constant):
        return isinstance(node.value, str)
    return isinstance(node, (ast.Tuple, ast.List, ast.Set)) and any(_string_operand(e) for e in node.elts)


def mode_string_comparisons(path: pathlib.Path) -> list[str]:
    """Comparisons of a mode (:data:`MODE_NAMES`) with a string literal, as ``file:line: code``."""
    hits = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            if any(_mode_operand(o) for o in operands) and any(_string_operand(o) for o in operands):
                hits.append(f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name}:{node.lineno}: "
                            f"{ast.unparse(node)}")
    return hits


def test_modes_are_compared_as_members_of_their_enumerations():
    hits = [h for p in SOURCES for h in mode_string_comparisons(p)]
    assert not hits, "modes compared against string literals (use the enumeration's members):\n" + "\n".join(hits)


def test_the_mode_check_finds_string_comparisons(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f(sc, layout, noise, ObsMode):\n"
                      "    return (sc.obs_mode == 'truth', layout['obs_mode'] in ('estimate',), noise.gps != 'colored',\n"
                      "            sc.obs_mode is ObsMode.TRUTH, sc.name == 'x')\n")
    hits = mode_string_comparisons(sample)
    assert len(hits) == 3 and "'truth'" in hits[0] and "'estimate'" in hits[1] and "'colored'" in hits[2]


#: The observation schema's scales (sim/observations.py): no other module multiplies or divides an
#: observation by one written as a number.
def _schema_scales() -> set[float]:
    from uav_pursuit_env.sim import observations

    return {float(v) for k, v in vars(observations).items() if k.endswith("_SCALE") and np.ndim(v) == 0} - {1.0}


def literal_scales(path: pathlib.Path, scales: set[float]) -> list[str]:
    """Products and quotients of an observation array (:data:`OBSERVATION_NAMES`) with a number that
    is one of the schema's scales, as ``file:line: code``."""
    hits = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Div)):
            sides = (node.left, node.right)
            number = any(isinstance(x, ast.Constant) and isinstance(x.value, (int, float)) and float(x.value) in scales
                         for x in sides)
            names = {n.id if isinstance(n, ast.Name) else n.attr for x in sides for n in ast.walk(x)
                     if isinstance(n, (ast.Name, ast.Attribute))}
            if number and names & OBSERVATION_NAMES:
                hits.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return hits


def test_no_observation_scale_is_written_as_a_number_outside_the_schema():
    scales = _schema_scales()
    assert {100.0, 20.0, 5.0} <= scales
    hits = [h for p in SOURCES if p.name != "observations.py" for h in literal_scales(p, scales)]
    assert not hits, "observation scales written as numbers (read them from sim/observations.py):\n" + "\n".join(hits)


def test_the_scale_check_finds_literals(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f(obs, tgt, L):\n    return obs[..., 0] * 100.0, tgt / 20, obs * L, obs * 3.0\n")
    hits = literal_scales(sample, {100.0, 20.0, 5.0})
    assert len(hits) == 2 and "100.0" in hits[0] and "20" in hits[1]
