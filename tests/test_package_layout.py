"""
The package's layout: the plugin (``sb3_toc`` without ``lab``) never imports the experiment framework
(:mod:`sb3_toc.lab`) nor PyBullet, and no import cycle runs through sb3_toc's modules.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import sb3_toc

PACKAGE_DIR = Path(sb3_toc.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(path): path for path in sorted(PACKAGE_DIR.rglob("*.py"))}


def _imports(name: str, top_level_only: bool) -> set[str]:
    """:return: the sb3_toc modules ``name`` imports (``from package import module`` counts as the module)"""
    path = MODULES[name]
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                found.add(f"{source}.{alias.name}" if f"{source}.{alias.name}" in MODULES else source)
    return {module for module in found if module.split(".")[0] == "sb3_toc"}


def _is_lab(module: str) -> bool:
    return module == "sb3_toc.lab" or module.startswith("sb3_toc.lab.")


PLUGIN = sorted(name for name in MODULES if not _is_lab(name) and name != "sb3_toc.__main__")


def test_layout_found_the_package():
    assert {"sb3_toc", "sb3_toc.wrapper", "sb3_toc.callback", "sb3_toc.lab", "sb3_toc.lab.phases"} <= set(MODULES)
    assert _imports("sb3_toc.lab.sweep_plan", top_level_only=True) >= {"sb3_toc.lab.phases", "sb3_toc.lab.spec"}


@pytest.mark.parametrize("module", PLUGIN)
def test_plugin_module_does_not_import_the_lab(module):
    assert not {name for name in _imports(module, top_level_only=True) if _is_lab(name)}


def test_no_import_cycle():
    """Every import, function-level ones included, except the root's lazy forwarding of moved names."""
    graph = {name: _imports(name, top_level_only=name == "sb3_toc") for name in MODULES}

    def cycle_from(start: str) -> list[str] | None:
        stack = [(start, [start])]
        seen = set()
        while stack:
            node, path = stack.pop()
            for nxt in graph.get(node, ()):
                if nxt == start:
                    return [*path, nxt]
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, [*path, nxt]))
        return None

    cycles = [cycle for cycle in map(cycle_from, graph) if cycle]
    assert not cycles, cycles


def test_importing_the_plugin_loads_neither_lab_nor_pybullet():
    code = (
        "import sys, sb3_toc; "
        "bad = sorted(m for m in sys.modules if m.startswith(('sb3_toc.lab', 'pybullet', 'minitouch_envs'))); "
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_moved_names_still_import_from_the_root_with_a_warning():
    import sb3_toc.lab

    for name in sb3_toc.MOVED_TO_LAB:
        with pytest.warns(DeprecationWarning, match=f"sb3_toc.lab.{name}"):
            assert getattr(sb3_toc, name) is getattr(sb3_toc.lab, name)
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        sb3_toc.nonexistent  # noqa: B018


def test_minitouch_without_pybullet_says_how_to_install_it():
    # PyBullet made unimportable, as on a machine where only the plugin was installed.
    code = (
        "import sys\n"
        "sys.modules.update(pybullet=None, pybullet_data=None, pybullet_utils=None)\n"
        "import sb3_toc\n"
        "try:\n"
        "    import minitouch_envs\n"
        "except ImportError as error:\n"
        "    print(type(error).__name__, error)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "pip install 'sb3-toc[minitouch]'" in out, out
