"""The packages import one way (config → world → env → model → train_config → runs → train → nav → export → cli,
experiments on top): no import cycle among distnav's, the CLI's and the experiments' modules, counting imports
inside functions too, and distnav's own layers in that order."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT

PACKAGES = {"distnav": ROOT / "distnav", "distnav_runtime": ROOT / "runtime" / "distnav_runtime", "distnav_cli": ROOT / "cli", "experiments": ROOT / "experiments"}


def module_files() -> dict[str, Path]:
    modules = {}
    for package, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = [package, *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports, anywhere in the file (``from a import b`` counts a.b if it is a module;
    a relative ``from .a import b``, the CLI's form, counts as the absolute one)."""
    found = set()
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and (node.module or node.level):
            base = package[:len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            targets = [module] + [f"{module}.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            # A module importing its own package's __init__ (or a parent package) is not a cycle worth naming.
            if target and target != name and not name.startswith(target + "."):
                found.add(target)
    return found


def test_no_import_cycles():
    modules = module_files()
    graph = {name: imports_of(name, path, set(modules)) for name, path in modules.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt):] + [nxt] if nxt in stack else [node, nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert not cycles, "\n".join(" → ".join(c) for c in cycles)


LAYERS = ("distnav.errors", "distnav.config", "distnav.io", "distnav.precision", "distnav.world", "distnav.env",
          "distnav.model", "distnav.train_config", "distnav.runs", "distnav.train", "distnav.nav", "distnav.export")
"""distnav's layers, bottom up (a subpackage counts as one): each imports only layers before it."""


def layer_of(module: str) -> str | None:
    return next((layer for layer in LAYERS if module == layer or module.startswith(layer + ".")), None)


def test_distnav_layers_import_only_the_layers_below():
    modules = module_files()
    for name, path in modules.items():
        here = layer_of(name)
        if here is None:
            continue
        for target in imports_of(name, path, set(modules)):
            there = layer_of(target)
            if there is not None and there != here:
                assert LAYERS.index(there) < LAYERS.index(here), f"{name} imports {target}: {here} sits below {there}"


def test_the_library_never_imports_the_cli_or_the_experiments():
    modules = module_files()
    for name, path in modules.items():
        if name.startswith("distnav."):
            bad = {m for m in imports_of(name, path, set(modules)) if not m.startswith("distnav")
                   or m.startswith("distnav_cli")}
            assert not bad, f"{name} imports {bad}"


REPORT_LAYERS = ("experiments.report.load", "experiments.report.claims", "experiments.report.render")
"""The report's layers, bottom up: each may import the ones before it, never one after it."""
FILE_READS = ("open(", "read_text", "read_bytes", "json.load", "torch.load", ".glob(", "is_file(", "RunDir")


def test_the_report_loads_then_decides_then_renders():
    modules = module_files()
    for k, layer in enumerate(REPORT_LAYERS):
        above = set(REPORT_LAYERS[k + 1:])
        found = imports_of(layer, modules[layer], set(modules))
        assert not found & above, f"{layer} imports the layer(s) above it: {found & above}"
    # The render layer formats what it is given: the loaded facts reach it as arguments, not through load.
    assert "experiments.report.load" not in imports_of("experiments.report.render",
                                                       modules["experiments.report.render"], set(modules))
    # A claim is a pure function of the loaded facts: the claims module reads no file.
    source = modules["experiments.report.claims"].read_text()
    assert not [word for word in FILE_READS if word in source], "experiments/report/claims.py reads files"


def test_the_runtime_imports_nothing_of_the_training_stack():
    modules = module_files()
    for name, path in modules.items():
        if name.startswith("distnav_runtime"):
            bad = {m for m in imports_of(name, path, set(modules)) if not m.startswith("distnav_runtime")}
            assert not bad, f"{name} imports {bad}: the robot-side runtime needs only numpy and onnxruntime"
