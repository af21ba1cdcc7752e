"""The package's shape: no import cycles, and imports running one way (docs/layout.md)."""

import ast
import pathlib

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "jaxmca"

PLATFORM_MODEL = {"jaxmca.constants", "jaxmca.files", "jaxmca.records", "jaxmca.filters", "jaxmca.envelope", "jaxmca.arrays", "jaxmca.so3", "jaxmca.robot", "jaxmca.kinematics", "jaxmca.platform", "jaxmca.jax_backend"}
LEARNING = {"jaxmca.env", "jaxmca.ppo", "jaxmca.training", "jaxmca.train", "jaxmca.sweep", "jaxmca.export", "jaxmca.run_folder", "jaxmca.gym_env", "jaxmca.warm_start", "jaxmca.apg"}


def module_names() -> dict[str, pathlib.Path]:
    names = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def import_graph() -> dict[str, set[str]]:
    """module -> the jaxmca modules it imports anywhere (function bodies too), including the package
    ``__init__``s that importing a submodule runs (those of the importer's own packages excepted)."""
    modules = module_names()
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    targets.add(sub if sub in modules else node.module)
        edges = set()
        for target in (t for t in targets if t in modules):
            parts = target.split(".")
            for i in range(1, len(parts) + 1):
                ancestor = ".".join(parts[:i])
                if ancestor in modules and not (name == ancestor or name.startswith(ancestor + ".")):
                    edges.add(ancestor)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_cycles():
    graph = import_graph()
    assert {"jaxmca.deploy.mca", "jaxmca.reference.datasets", "jaxmca.training"} <= set(graph)
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_imports_run_one_way():
    """The platform model imports nothing around it; the stages around the core (reference data,
    deployment, baselines, validation) never import the learning code."""
    graph = import_graph()
    for name, edges in graph.items():
        if name in PLATFORM_MODEL:
            assert edges <= PLATFORM_MODEL, (name, edges - PLATFORM_MODEL)
        if name.split(".")[1:2] in (["reference"], ["deploy"], ["baselines"], ["validation"], ["serve"]):
            assert not edges & LEARNING, (name, edges & LEARNING)
