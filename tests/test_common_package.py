"""The decision packages build on atm_common alone: none of them needs the simulator.

Three independent checks per decision package (atm_reach, atm_runway, atm_trajectory):
every module imports in a fresh interpreter in which ``import atm_sim`` fails; no import
statement anywhere in its sources (functions included, where imports are lazy) names
atm_sim; its package.xml does not depend on it. atm_common itself depends on no package of
ours but the interfaces.
"""

from __future__ import annotations

import ast
import importlib.util
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

pytestmark = [pytest.mark.unit, pytest.mark.slow]

REPO = pathlib.Path(__file__).resolve().parents[1]
DECISION_PACKAGES = ("atm_reach", "atm_runway", "atm_trajectory")

#: Run in a child interpreter: block atm_sim, import every module of the package, report.
IMPORT_ALL = """
import importlib, importlib.abc, pkgutil, sys

class BlockSimulator(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "atm_sim" or name.startswith("atm_sim."):
            raise ImportError(f"{name} is blocked: decision packages must not need the simulator")
        return None

sys.meta_path.insert(0, BlockSimulator())
package = importlib.import_module(sys.argv[1])
modules = pkgutil.walk_packages(package.__path__, package.__name__ + ".")
names = [package.__name__] + [info.name for info in modules]
for name in names:
    importlib.import_module(name)
assert not any(n == "atm_sim" or n.startswith("atm_sim.") for n in sys.modules)
print(len(names))
"""


def _package_dir(package: str) -> pathlib.Path:
    spec = importlib.util.find_spec(package)
    assert spec is not None and spec.submodule_search_locations, f"{package} is not installed"
    return pathlib.Path(next(iter(spec.submodule_search_locations)))


def _imported_modules(source: pathlib.Path) -> set[str]:
    """Top-level names of every module an import statement in ``source`` names (any depth)."""
    names = set()
    for node in ast.walk(ast.parse(source.read_text(), filename=str(source))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def _dependencies(package: str) -> set[str]:
    root = ElementTree.parse(REPO / "src" / package / "package.xml").getroot()
    return {
        element.text.strip() for element in root if element.tag.endswith("depend") and element.text
    }


@pytest.mark.parametrize("package", DECISION_PACKAGES + ("atm_common",))
def test_every_module_imports_with_the_simulator_blocked(package):
    run = subprocess.run(
        [sys.executable, "-c", IMPORT_ALL, package], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert int(run.stdout.split()[-1]) >= 5  # the walk found the package's modules


@pytest.mark.parametrize("package", DECISION_PACKAGES + ("atm_common",))
def test_no_source_names_the_simulator(package):
    sources = sorted(_package_dir(package).rglob("*.py"))
    assert sources
    offenders = [str(path) for path in sources if "atm_sim" in _imported_modules(path)]
    assert not offenders, offenders


@pytest.mark.parametrize("package", DECISION_PACKAGES)
def test_decision_package_manifest_depends_on_common_not_simulator(package):
    dependencies = _dependencies(package)
    assert "atm_common" in dependencies
    assert "atm_sim" not in dependencies


def test_common_depends_on_no_node_package():
    ours = {name for name in _dependencies("atm_common") if name.startswith("atm_")}
    assert ours == {"atm_msgs"}
    assert "atm_common" in _dependencies("atm_sim")
