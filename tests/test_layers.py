"""Rooms with one-way doors: the package's layers import only the layers before them, nothing reaches for
another module's private names, and only the simulation layer and the env touch MjData."""

import ast
import pathlib
import subprocess
import sys

import pytest

import dobc_mj

PKG = pathlib.Path(dobc_mj.__file__).parent
ROOT = PKG.parent
#: Layer of each subpackage: a module may import its own subpackage and lower layers only.
LAYERS = {"model": 0, "control": 1, "physics": 2, "evaluation": 3, "envs": 4, "viz": 4, "jobs": 5, "cli": 6}
#: Attributes of other libraries' objects that have a leading underscore by their design (not ours).
FOREIGN_PRIVATE = {"_address"}  # mujoco: the raw mjModel*/mjData* pointer handed to the compiled kernels


def _modules():
    """(dotted name, path) of every module of the package, envs/ included (dobc_mj/envs links to it)."""
    seen = set()
    for path in sorted([*PKG.rglob("*.py"), *(PKG / "envs").glob("*.py")]):
        real = path.resolve()
        if real in seen:
            continue
        seen.add(real)
        rel = path.relative_to(PKG).with_suffix("")
        parts = ("dobc_mj", *rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


MODULES = dict(_modules())


def _imports(name: str, path: pathlib.Path) -> set[str]:
    """Every ``dobc_mj`` module ``name`` imports (at any depth of the file, lazy imports included)."""
    tree = ast.parse(path.read_text())
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES}
    return {m for m in out if m.split(".")[0] == "dobc_mj" and m in MODULES}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(name: str):
    parts = name.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def test_the_graph_sees_every_layer():
    assert {name.split(".")[1] for name in MODULES if "." in name} >= set(LAYERS)
    assert "dobc_mj.envs.shear_frame_v0" in MODULES and GRAPH["dobc_mj.envs.shear_frame_v0"]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_go_down_the_layers(name):
    mine = _layer(name)
    if mine is None:  # dobc_mj/__init__.py: the light top level
        assert all(_layer(m) == 0 for m in GRAPH[name] if m != name), GRAPH[name]
        return
    for target in GRAPH[name]:
        theirs = _layer(target)
        same = target.split(".")[:2] == name.split(".")[:2]
        assert same or theirs is None or theirs < mine, f"{name} (layer {mine}) imports {target} (layer {theirs})"


def test_no_import_cycles():
    import graphlib

    order = graphlib.TopologicalSorter({k: v - {k} for k, v in GRAPH.items()})
    order.static_order()  # raises CycleError naming the cycle


def _own_private_names(tree) -> set[str]:
    """Private names a module defines itself (functions, classes, attributes it assigns)."""
    own = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            own.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            own.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
    return {n for n in own if n.startswith("_")}


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_reads_another_modules_privates(name):
    tree = ast.parse(MODULES[name].read_text())
    own = _own_private_names(tree)
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dobc_mj"):
            bad += [f"from {node.module} import {a.name}" for a in node.names if a.name.startswith("_")]
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            owner = node.value
            if isinstance(owner, ast.Name) and owner.id in ("self", "cls"):
                continue
            if node.attr in FOREIGN_PRIVATE or node.attr in own:  # a module's own objects, another instance
                continue
            bad.append(f"line {node.lineno}: .{node.attr}")
    assert not bad, f"{name} reads private names of other objects: {bad}"


@pytest.mark.parametrize("layer", ["model", "control"])
def test_model_and_control_never_import_mujoco(layer):
    mods = [m for m in MODULES if _layer(m) == LAYERS[layer]]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods)
            + "sys.exit(1 if any(m.split('.')[0] == 'mujoco' for m in sys.modules) else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0, f"dobc_mj.{layer} pulls in mujoco"


def test_import_dobc_mj_is_light():
    code = ("import sys, dobc_mj\nheavy = [m for m in ('mujoco', 'gymnasium', 'matplotlib', 'cvxpy', 'rerun') "
            "if m in sys.modules]\nprint(heavy)\nsys.exit(1 if heavy else 0)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, f"import dobc_mj imports {run.stdout.strip()}"


def test_only_the_simulation_layer_and_env_touch_mjdata():
    allowed = {PKG / "physics" / "simulation.py", PKG / "physics" / "kernels.py", PKG / "physics" / "batch.py",
               PKG / "physics" / "validate.py", PKG / "envs" / "shear_frame_v0.py",
               PKG / "physics" / "hysteresis.py"}  # fmt: skip  (hysteresis: MuJoCo callbacks of hysteretic storeys)
    for name, path in MODULES.items():
        if path in allowed:
            continue
        tree = ast.parse(path.read_text())
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | {
            a.attr for a in ast.walk(tree) if isinstance(a, ast.Attribute)}
        assert "MjData" not in names and "mj_step" not in names, f"{name} touches MjData"
