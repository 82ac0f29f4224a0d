"""The package's import graph runs one way: no circle, no import back up the layers."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lerobot_safari"
# The policy itself (what runs unchanged on a real robot): never imports the sims, recording or experiments.
POLICY_CORE = (
    "configuration_safari", "modeling_safari", "networks", "imagination", "planner", "calibration", "vision",
    "checkpoint", "normalization", "inputs",
)  # fmt: skip


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """Each module of the package and the package modules it imports (at module level or inside functions)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lerobot_safari"):
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    targets.add(sub if sub in modules else node.module)
            elif isinstance(node, ast.Import):
                targets |= {a.name for a in node.names if a.name.startswith("lerobot_safari")}
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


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


def test_no_import_runs_back_up_the_layers():
    graph = import_graph()
    bad = []
    for name, targets in graph.items():
        short = name.removeprefix("lerobot_safari.")
        for t in targets:
            layer = t.removeprefix("lerobot_safari.").split(".")[0]
            if short.startswith("record") and layer in ("experiments", "cli"):
                bad.append((name, t))
            if short.startswith(("envs", "experiments")) and layer == "cli":
                bad.append((name, t))
            if short in POLICY_CORE and layer in ("envs", "record", "experiments", "cli", "processor_safari"):
                bad.append((name, t))
    assert bad == []
