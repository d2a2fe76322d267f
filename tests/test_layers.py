"""The layers of the project, enforced on the source (docs/architecture.md).

``halfcar_gym`` (Gymnasium environments) → ``validation`` (application) →
``linear_design`` (synthesis on the linear model) → ``halfcar_mj`` (foundations and the
nonlinear model):

* ``halfcar_mj`` never imports ``linear_design`` or ``validation`` (its ``__main__``, the
  program entry point above every layer, hands over to ``validation.cli``);
* ``linear_design`` never imports mujoco or ``validation``;
* nothing below ``halfcar_gym`` imports it or Gymnasium (0.3 s the command line skips);
* no module imports another module's private (``_name``) names;
* module-level imports form no cycle;
* imports inside functions are only of heavy or optional third-party packages, so a
  reader sees every dependency of a module at its top.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cli_helpers import fresh_python

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("halfcar_mj", "linear_design", "validation", "halfcar_gym")
#: Third-party packages a function may import: each costs ≥ 0.3 s to import or is needed
#: by one command only (measured with python -X importtime on this machine), and the
#: command line must answer bad input within a second.
HEAVY = {
    "control": "1.1 s (python-control)", "cvxpy": "0.8 s, H-infinity LMIs only", "clarabel": "LMI solver",
    "scs": "LMI solver", "scipy.signal": "0.7 s", "scipy.stats": "0.5 s", "scipy.integrate": "0.6 s",
    "filterpy": "0.9 s",
    "matplotlib": "0.6 s, figures only", "distributed": "0.5 s, Dask sweeps only", "dask": "Dask only",
    "pygad": "genetic algorithm only", "imageio_ffmpeg": "video only", "PIL": "PNG frames only",
    "OpenGL": "rendering only",
    "numba": "0.2 s, the compiled loop only",
    "halfcar_mj.tick_kernel": "imports Numba and compiles (or loads) the kernel: the compiled loop only",
    "halfcar_mj.car_kernel": "imports Numba and compiles (or loads) the kernel: the compiled loop only",
    "torch": "2 s, the [rl] extra's training only", "stable_baselines3": "the [rl] extra's training only",
}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if f.stem == "__init__" else parts)] = f
    out["halfcar_mj.mjcf"] = ROOT / "mjcf" / "__init__.py"
    out["linear_design.designs"] = ROOT / "designs" / "__init__.py"
    return out


MODULES = _modules()


def _imports(tree: ast.AST, module: str):
    """(node, imported module, names, at module level) for every import in a module."""
    package = module if MODULES[module].stem == "__init__" else module.rsplit(".", 1)[0]
    top = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node, a.name, [], id(node) in top
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names = [a.name for a in node.names]
            if base in MODULES or any(f"{base}.{n}" in MODULES for n in names):
                yield node, base, names, id(node) in top
            else:
                yield node, base, names, id(node) in top


def _in_try_import_error(tree: ast.AST, node: ast.AST) -> bool:
    for t in ast.walk(tree):
        if isinstance(t, ast.Try) and node in t.body:
            return True
    return False


def _parsed():
    return {m: ast.parse(f.read_text()) for m, f in MODULES.items()}


TREES = _parsed()


def _project(name: str) -> bool:
    return name.split(".")[0] in PACKAGES


@pytest.mark.parametrize("module", sorted(MODULES))
def test_layer_direction(module):
    top = module.split(".")[0]
    forbidden = {"halfcar_mj": ("linear_design", "validation", "halfcar_gym"),
                 "linear_design": ("validation", "mujoco", "halfcar_gym"),
                 # The command line does not pay Gymnasium's 0.3 s import.
                 "validation": ("halfcar_gym", "gymnasium"), "halfcar_gym": ()}[top]
    bad = [(node.lineno, name) for node, name, _, _ in _imports(TREES[module], module)
           if name.split(".")[0] in forbidden]
    assert not bad, f"{module} imports {bad}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_private_names_across_modules(module):
    tree = TREES[module]
    bad = []
    aliases = {}
    for node, name, names, _ in _imports(tree, module):
        if isinstance(node, ast.ImportFrom):
            for a in node.names:
                target = f"{name}.{a.name}"
                if target in MODULES:
                    aliases[a.asname or a.name] = target
                elif _project(name) and a.name.startswith("_") and not a.name.startswith("__") and name != module:
                    bad.append((node.lineno, f"from {name} import {a.name}"))
        else:
            for a in node.names:
                if _project(a.name):
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__")
                and aliases[node.value.id] != module):
            bad.append((node.lineno, f"{node.value.id}.{node.attr}"))
    assert not bad, f"{module} uses private names of other modules: {bad}"


def test_no_module_level_import_cycles():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for m, tree in TREES.items():
        for node, name, names, top in _imports(tree, m):
            if not top:
                continue
            targets = [name] if name in MODULES else []
            targets += [f"{name}.{n}" for n in names if f"{name}.{n}" in MODULES]
            if not targets and _project(name):
                targets = [name.split(".")[0]] if name.split(".")[0] in MODULES else []
            graph[m].update(t for t in targets if t != m)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_function_level_imports_only_for_heavy_third_party(module):
    tree = TREES[module]
    bad = []
    for node, name, names, top in _imports(tree, module):
        if top or _in_try_import_error(tree, node):
            continue
        if not any(name == h or name.startswith(h + ".") for h in HEAVY):
            bad.append((node.lineno, name))
    assert not bad, f"{module} imports inside functions: {bad} (allowed only: {sorted(HEAVY)})"


def test_the_cli_lives_in_the_application_layer():
    text = (ROOT / "pyproject.toml").read_text()
    assert 'halfcar-mj = "validation.cli:main"' in text
    assert not (ROOT / "halfcar_mj" / "cli.py").exists()


def test_linear_design_and_the_shared_tick_never_import_mujoco_even_transitively():
    """Every linear_design module, the law descriptions both layers share and the linear
    engine's compiled tick, imported in a fresh interpreter: no MuJoCo, no application layer."""
    code = ("import importlib, pkgutil, sys, linear_design\n"
            "for m in pkgutil.iter_modules(linear_design.__path__):\n"
            "    importlib.import_module('linear_design.' + m.name)\n"
            "import halfcar_mj.laws, halfcar_mj.compiled, halfcar_mj.jit\n"
            "if halfcar_mj.compiled.available():\n"
            "    import halfcar_mj.tick_kernel\n"
            "print(sorted(k for k in sys.modules if k.split('.')[0] in ('mujoco', 'validation', 'halfcar_gym')))\n"
            "print(len([k for k in sys.modules if k.startswith('linear_design.')]))")
    found, n = fresh_python(code)[:2]
    assert found == "[]", found
    assert int(n) >= 20
