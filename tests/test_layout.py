"""The package's import graph runs one way: no circle, no import back up the layers."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "lerobot_safari"
# The policy itself (what runs unchanged on a real robot): never imports the sims, recording or experiments.
POLICY_CORE = (
    "configuration_safari", "modeling_safari", "networks", "imagination", "planner", "calibration", "vision",
    "checkpoint", "normalization", "inputs", "judge", "seeds", "kernels", "quiet", "stats", "viewer",
)  # fmt: skip
# The repository's layers, bottom up: a module imports only from its own layer or the ones below it.
LAYERS = (
    ("core", lambda s: s in POLICY_CORE),
    ("policies", lambda s: s in (
        "configuration_safari_guard", "modeling_safari_guard", "processor_safari", "processor_safari_guard",
        "hub", "training")),
    ("envs", lambda s: s == "envs" or s.startswith("envs.")),
    ("evaluation", lambda s: s in ("evaluation", "live_view", "replay")),
    ("record", lambda s: s == "record" or s.startswith("record.")),
    ("cli", lambda s: s == "cli" or (s.startswith("cli.") and s not in HARNESS_CLI)),
    ("experiments", lambda s: s == "experiments" or s.startswith("experiments.")),
    ("harness cli", lambda s: s in HARNESS_CLI),
    ("outside", lambda s: s.split(".")[0] in ("scripts", "tests", "safari_reach_plugin", "lerobot_policy_safari")),
)  # fmt: skip
HARNESS_CLI = ("cli.experiment", "cli.quickstart", "cli.launch")
FIRST_PARTY = ("lerobot_safari", "lerobot_policy_safari", "scripts", "tests", "safari_reach_plugin")


def repository_modules() -> dict[str, Path]:
    """Every Python module of the repository by its import name: the package, the top-level shim, scripts/,
    tests/ and the user-task fixture package (imported by its own name, as a user's package would be)."""
    files = [
        *PACKAGE.rglob("*.py"),
        *REPO.glob("*.py"),
        *(REPO / "scripts").glob("*.py"),
        *(REPO / "tests").rglob("*.py"),
    ]
    modules = {}
    for path in files:
        base = REPO / "tests" / "user_task" if "user_task" in path.parts else REPO
        rel = path.relative_to(base).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        modules[".".join(parts)] = path
    return modules


def module_name(path: Path) -> str:
    return next(name for name, p in repository_modules().items() if p == path)


def import_graph() -> dict[str, set[str]]:
    """Each module of the repository and the repository modules it imports (at module level or in functions)."""
    modules = repository_modules()
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(FIRST_PARTY):
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    targets.add(sub if sub in modules else node.module)
            elif isinstance(node, ast.Import):
                targets |= {a.name for a in node.names if a.name.startswith(FIRST_PARTY)}
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def layer(module: str) -> int | None:
    """The index in LAYERS of a repository module (None: the package root, which only registers)."""
    short = module.removeprefix("lerobot_safari.") if module != "lerobot_safari" else None
    if short is None:
        return None
    return next(i for i, (_, member) in enumerate(LAYERS) if member(short))


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_circle():
    graph = {k: v - {"lerobot_safari"} for k, v in import_graph().items()}  # the root only registers
    assert cycles(graph) == []


def test_every_module_of_the_repository_has_a_layer():
    assert all(layer(m) is not None for m in repository_modules() if m != "lerobot_safari")
    assert {
        "lerobot_policy_safari",
        "scripts.results_index",
        "tests.test_layout",
        "safari_reach_plugin",
    } <= set(repository_modules())


def test_no_import_runs_back_up_the_layers():
    bad = [
        (name, LAYERS[layer(name)][0], t, LAYERS[layer(t)][0])
        for name, targets in import_graph().items()
        if name != "lerobot_safari"
        for t in targets
        if t != "lerobot_safari" and layer(t) > layer(name)
    ]
    assert bad == []


def test_the_policy_core_and_the_plain_install_never_import_the_harness_or_its_extra():
    """Outside the harness (experiments/ and its two commands) no module imports it or the experiments extra
    (read from pyproject.toml: what a plain `pip install .` lacks)."""
    import re
    import tomllib

    harness = {i for i, (n, _) in enumerate(LAYERS) if n in ("experiments", "harness cli", "outside")}
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    extra = tuple(re.split(r"[<>=\[ ;]", r)[0] for r in project["optional-dependencies"]["experiments"])
    assert extra and all(e not in " ".join(project["dependencies"]) for e in extra)
    bad = []
    for name, path in repository_modules().items():
        if name == "lerobot_safari" or layer(name) in harness:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            bad += [(name, n) for n in names if n.split(".")[0] in extra]
    assert bad == []
