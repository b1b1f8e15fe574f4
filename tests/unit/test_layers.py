"""The layers of docs/layers.md, checked on the source: every import of every module of every
package, read with ast (nothing is imported), against what its layer may import."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LIBRARY, SDK, TOOLING = "ling", "ling_client", "ling_tools"
SERVICES = {
    package.name: package
    for package in sorted((ROOT / "services").glob("*/src/*"))
    if (package / "__init__.py").is_file()
}
PACKAGES = {
    LIBRARY: ROOT / "libs/ling/src/ling",
    SDK: ROOT / "libs/client/src/ling_client",
    TOOLING: ROOT / "tools/src/ling_tools",
    **SERVICES,
}
# Where the tooling may be imported from, besides the tooling itself.
TOOLING_USERS = (ROOT / "tests", ROOT / "bench")


def imported(source: str) -> set[str]:
    """The top-level packages a module's source imports, wherever in the module (functions
    too); relative imports stay inside their package and are left out."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found


def forbidden(package: str) -> set[str]:
    """What a package's modules must not import."""
    if package == LIBRARY:
        return {SDK, TOOLING, *SERVICES}
    if package == SDK:
        return {TOOLING, *SERVICES}
    if package in SERVICES:
        return {TOOLING, *(set(SERVICES) - {package})}
    return set()


def violations(package: str, folder: Path) -> list[str]:
    return [
        f"{path.relative_to(ROOT)} imports {name}"
        for path in sorted(folder.rglob("*.py"))
        for name in sorted(imported(path.read_text()) & forbidden(package))
    ]


def test_the_reader_finds_imports_anywhere_in_a_module() -> None:
    source = (
        "import ling.bus, os\n"
        "from ling_client import LearnerClient\n"
        "from . import sibling\n"
        "def later():\n"
        "    from learner.peers import Kind\n"
    )
    assert imported(source) == {"ling", "os", "ling_client", "learner"}


def test_every_layer_is_where_the_page_says() -> None:
    assert set(SERVICES) == {"translator", "learner", "knowledge", "robot_adapter"}
    for package, folder in PACKAGES.items():
        assert (folder / "__init__.py").is_file(), package


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_a_package_imports_only_the_layers_below_it(package: str) -> None:
    assert violations(package, PACKAGES[package]) == []


def test_only_tests_and_benchmarks_import_the_tooling() -> None:
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        inside = path.relative_to(ROOT).parts
        if inside[0].startswith(".") or path.is_relative_to(PACKAGES[TOOLING]):
            continue
        if any(path.is_relative_to(user) for user in TOOLING_USERS):
            continue
        if TOOLING in imported(path.read_text()):
            found.append(str(path.relative_to(ROOT)))
    assert found == []


def test_the_examples_use_the_sdk_and_the_library_only() -> None:
    """What a user's script can do: no service's internals, no tooling."""
    examples = ROOT / "examples"
    found = [
        f"{path.name} imports {name}"
        for path in sorted(examples.glob("*.py"))
        for name in sorted(imported(path.read_text()) & {TOOLING, *SERVICES})
    ]
    assert sorted(examples.glob("*.py")) and found == []
