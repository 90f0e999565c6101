"""The dependency rule (README, "Layers"): a module imports only from its own
layer or the layers below it, model and hdl never import each other, and no
project import hides inside a function, except in the command-line hook
modules (`cli.py`), whose lazy imports keep `brfcore --help` fast."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# the source folders and the package each is installed as (pyproject.toml)
FOLDERS = {"brfcore": "brfcore", "hdl": "brfcore.hdl", "model": "brfcore.model",
           "sim": "brfcore.sim"}

# bottom to top; a module may import from its own rank and the ranks below it
LAYERS = [
    ("bottom", ["brfcore", "brfcore.params", "brfcore.spec", "brfcore.registers",
                "brfcore.programs", "brfcore.outputs"]),
    ("model and hdl", ["brfcore.model", "brfcore.hdl"]),
    ("sim", ["brfcore.sim"]),
    ("driver", ["brfcore.driver"]),
    ("command-line support", ["brfcore.arguments"]),
    ("flows", ["brfcore.flows"]),
    ("application support", ["brfcore.apps", "brfcore.apps.media"]),
    ("applications", ["brfcore.apps.classify", "brfcore.apps.detect", "brfcore.apps.track"]),
    ("composed applications", ["brfcore.apps.demo", "brfcore.apps.system"]),
    ("cli", ["brfcore.cli", "brfcore.__main__"]),
]
# packages of one rank that must not import each other
INDEPENDENT = [{"brfcore.model", "brfcore.hdl"},
               {"brfcore.apps.classify", "brfcore.apps.detect", "brfcore.apps.track"}]


def modules():
    """{module name: path} of every project module."""
    found = {}
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join([package] + parts)] = path
    return found


def _group(name, groups):
    """The longest entry of `groups` that `name` is or lies inside."""
    best = None
    for group in groups:
        if (name == group or name.startswith(group + ".")) and \
                (best is None or len(group) > len(best)):
            best = group
    return best


def rank(name):
    groups = {g: r for r, (_, gs) in enumerate(LAYERS) for g in gs}
    group = _group(name, groups)
    if group is None:
        raise AssertionError(f"{name} is in no layer of tests/test_layers.py: add it")
    return groups[group], group


def imports(name, path):
    """[(line, imported module, inside a function)] of the project's imports in a module."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                      ast.Lambda))
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[:len(base) - child.level + 1]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                if target == "brfcore" or target.startswith("brfcore."):
                    targets = [target]
                    if not child.module:         # from . import a, b: modules of the package
                        targets = [f"{target}.{a.name}" for a in child.names]
                    found.extend((child.lineno, t, in_function) for t in targets)
            elif isinstance(child, ast.Import):
                found.extend((child.lineno, a.name, in_function) for a in child.names
                             if a.name == "brfcore" or a.name.startswith("brfcore."))
            visit(child, inner)

    visit(tree, False)
    return found


ALL = modules()


def _resolve(target):
    """The module an import names (a name imported from a package counts as the package)."""
    while target not in ALL and "." in target:
        target = target.rpartition(".")[0]
    return target


@pytest.mark.parametrize("name", sorted(ALL))
def test_imports_go_down(name):
    path = ALL[name]
    r, group = rank(name)
    bad = []
    for line, target, in_function in imports(name, path):
        target = _resolve(target)
        t, target_group = rank(target)
        where = f"{path.relative_to(ROOT)}:{line} imports {target}"
        if t > r:
            bad.append(f"{where}: layer {LAYERS[t][0]!r} is above {LAYERS[r][0]!r}")
        for independent in INDEPENDENT:
            if group in independent and target_group in independent and group != target_group:
                bad.append(f"{where}: {group} and {target_group} are independent")
        if in_function and path.name != "cli.py":
            bad.append(f"{where} inside a function (allowed only in cli.py hook modules)")
    assert not bad, "\n".join(bad)


def test_no_cycles():
    graph = {name: {_resolve(t) for _, t, f in imports(name, path) if not f} - {name}
             for name, path in ALL.items()}
    state = {}

    def walk(node, trail):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                raise AssertionError("import cycle: " + " -> ".join(trail + [node, nxt]))
            if nxt not in state:
                walk(nxt, trail + [node])
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            walk(name, [])


def test_the_rule_can_fail():
    """The checker sees an upward import, an import between independent
    packages and an import inside a function."""
    assert rank("brfcore.hdl.core")[0] < rank("brfcore.driver")[0]
    source = ("from ..driver import open_core\nfrom ..hdl import core\n"
              "def f():\n    from ..params import CoreParams\n")
    path = ROOT / "build" / "test_layers_probe.py"
    path.parent.mkdir(exist_ok=True)
    path.write_text(source)
    try:
        found = imports("brfcore.model.probe", path)
    finally:
        path.unlink()
    assert found == [(1, "brfcore.driver", False), (2, "brfcore.hdl", False),
                     (4, "brfcore.params", True)]
