"""The map of docs/architecture.md, checked against the code: the direction of the imports
between packages, no import cycles, an owner for every module, no document citing a file the
repository lacks, and the Python client importing only the standard library and numpy."""

from __future__ import annotations

import ast
import fnmatch
import re
import subprocess
import sys

import pytest

from harness.processes import REPO

PACKAGES = (
    "stewart_common",
    "protocol",
    "firmware_sim",
    "host",
    "calibration",
    "stewart_study",
    "harness",
    "benchmarks",
    "tests",
)
#: package -> the project packages it may import (itself always).
ALLOWED = {
    "stewart_common": set(),
    "protocol": set(),
    "firmware_sim": {"protocol", "stewart_common"},
    "host": {"protocol", "stewart_common", "firmware_sim"},
    "calibration": {"host", "protocol", "stewart_common", "firmware_sim"},
    "stewart_study": {"calibration", "host", "protocol", "stewart_common", "firmware_sim"},
    "harness": {"host", "protocol", "stewart_common", "firmware_sim", "calibration"},
}


def _module_name(path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _typing_only(tree) -> set[ast.AST]:
    """The imports under `if TYPE_CHECKING:`, which only the type checker runs."""
    return {
        node
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and isinstance(block.test, ast.Name) and block.test.id == "TYPE_CHECKING"
        for statement in block.body
        for node in ast.walk(statement)
    }


def _imports(path, *, runtime=False) -> set[str]:
    """Every project module a file imports (module level and inside functions); with `runtime`,
    not those imported for annotations only."""
    found = set()
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skipped = _typing_only(tree) if runtime else set()
    for node in ast.walk(tree):
        if node in skipped:
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found |= {f"{node.module}.{alias.name}" for alias in node.names}
    return {name for name in found if name.split(".")[0] in PACKAGES}


def _graph(*, runtime=False) -> dict[str, set[str]]:
    modules = {_module_name(p): p for top in PACKAGES for p in (REPO / top).rglob("*.py")}
    return {
        name: {m for m in _imports(path, runtime=runtime) if m in modules} - {name}
        for name, path in modules.items()
    }


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return _graph()


def test_packages_import_only_in_the_documented_direction(graph):
    wrong = [
        f"{module} imports {target}"
        for module, targets in graph.items()
        for target in targets
        if module.split(".")[0] in ALLOWED
        and target.split(".")[0] not in ALLOWED[module.split(".")[0]] | {module.split(".")[0]}
    ]
    assert wrong == []


def test_only_the_simulated_world_of_the_host_imports_firmware_sim(graph):
    wrong = [
        module
        for module, targets in graph.items()
        if module.startswith("host.")
        and not module.startswith("host.sim")
        and any(t.startswith("firmware_sim") for t in targets)
    ]
    assert wrong == []


def test_only_the_simulation_its_commands_and_calibration_read_worlds(graph):
    """The host is given cameras files, never the simulated world's truth (host.sim.world):
    outside tests and benchmarks (which use everything), only host.sim, host.commands,
    calibration and stewart_study (which sits above both) import it."""
    allowed = ("host.sim", "host.commands", "calibration", "stewart_study", "tests", "benchmarks")
    wrong = [
        module
        for module, targets in graph.items()
        if "host.sim.world" in targets and not any(module == a or module.startswith(a + ".") for a in allowed)
    ]
    assert wrong == []


def test_no_import_cycles():
    """Tarjan's strongly connected components of what Python imports: every one must be a single
    module. An import for annotations only (`if TYPE_CHECKING:`, e.g. the engines naming the
    LinkNode that holds them) is not run, so it makes no cycle."""
    graph = _graph(runtime=True)
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph.get(node, ()):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    assert cycles == []


def _tracked(*patterns: str) -> list:
    listed = subprocess.run(
        ["git", "ls-files", *patterns], cwd=REPO, capture_output=True, text=True, check=True
    )
    return [REPO / name for name in listed.stdout.split()]


def test_the_ownership_table_names_every_module():
    """Every module of the packages (a package's __init__ and __main__ aside) is in the table
    of docs/architecture.md, by its path or a pattern (`host/commands/<name>.py`: any name)."""
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    table = text[text.index("## Which module owns what") : text.index("## Conventions")]
    owners = {owner.replace("<name>", "*") for owner in re.findall(r"`([\w/.<>-]+)`", table)}
    modules = {
        str(path.relative_to(REPO))
        for top in PACKAGES
        for path in (REPO / top).rglob("*.py")
        if top != "tests" and path.name not in ("__init__.py", "__main__.py")
    }
    unowned = sorted(m for m in modules if not any(fnmatch.fnmatchcase(m, owner) for owner in owners))
    assert not unowned, f"docs/architecture.md, 'Which module owns what', lacks {unowned}"


#: Documents outside the repository that no file may cite, spelled in parts so that this file
#: does not cite them either (the project stands on its own: README.md, docs/, protocol/SPEC.md).
OUTSIDE_DOCUMENTS = tuple(
    "".join(parts) for parts in (("DESIGN", ".md"), ("contract", ".md"), ("..", "/shared"))
)


def test_no_file_cites_what_the_repository_does_not_contain():
    missing = []
    for path in _tracked("*.md", "*.py", "*.yaml", "*.toml"):
        text = path.read_text(encoding="utf-8")
        for bad in OUTSIDE_DOCUMENTS:
            if bad in text:
                missing.append(f"{path.relative_to(REPO)}: cites {bad}")
        if path.suffix == ".md":
            for cited in re.findall(
                r"(?<![\w/.-])((?:docs|protocol|examples|host|firmware_sim|calibration|benchmarks|"
                r"tests|harness|stewart_common|stewart_study)/[\w./-]*\w)(?![\w<*])",  # a path, not a pattern (<name>, *)
                text,
            ):
                if not (REPO / cited).exists():
                    missing.append(f"{path.relative_to(REPO)}: cites {cited}")
    assert missing == []


#: Imported here with pytest and hypothesis hidden, as in the main job's venv (`pip install -e .`).
_WITHOUT_TEST_EXTRAS = """
import importlib, pkgutil, sys
class Hide:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("pytest", "_pytest", "hypothesis"):
            raise ModuleNotFoundError(f"No module named {name!r}")
sys.meta_path.insert(0, Hide())
import benchmarks
for m in pkgutil.iter_modules(benchmarks.__path__):
    importlib.import_module("benchmarks." + m.name)
"""


def test_the_benchmarks_load_without_the_test_extras():
    """`python -m benchmarks` runs in the main job's venv: no benchmark takes pytest or
    hypothesis in at import (the rows that need them import them inside and say so)."""
    done = subprocess.run(
        [sys.executable, "-c", _WITHOUT_TEST_EXTRAS],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr.strip().splitlines()[-1:]


def test_the_client_needs_only_the_standard_library_and_numpy():
    found = subprocess.run(
        [sys.executable, "-c", "import sys, host.client; print(' '.join(sorted(sys.modules)))"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    heavy = {"scipy", "yaml", "cv2", "fastapi", "cantools", "can"}
    assert not heavy & {name.split(".")[0] for name in found}
    from host.client import POSE_AXES as CLIENT_AXES
    from host.kinematics import POSE_AXES

    assert CLIENT_AXES == POSE_AXES
