"""Imports go only downward through the layers of issue 10; nobody but its users imports the generator.

Every ``import``/``from ... import`` of every module under ``src/manicast`` is read with :mod:`ast`
(lazy imports inside functions and ``TYPE_CHECKING`` blocks count too). The layers, lowest first::

    base (conventions, skeleton, world, rundirs, device, config_overrides, the package root)
    data -> forecast | robot -> planner -> tasks -> sim | runtime -> report -> reproduce -> cli

A module may import its own part and any lower layer; ``forecast`` and ``robot`` share a layer and
never import each other (``sim`` and ``runtime`` share one and may: the control-loop seam), and
``planner`` never imports ``forecast`` (they meet through the forecast
array and the ``Forecaster`` protocol). The generator ``manicast.data.synth`` is imported only by
itself, ``reproduce``, ``cli.data_synth`` and tests.

A known violation that another branch of issue 10 removes is listed in :data:`KNOWN` with the reason;
an entry that no longer occurs fails the test, so the list only shrinks.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: Layer of each part (a part is the first name under ``manicast``); equal ranks never import each other.
RANK: dict[str, int] = {
    "base": 0,
    "data": 1,
    "forecast": 2,
    "robot": 2,
    "planner": 3,
    "tasks": 4,
    "sim": 5,
    "runtime": 5,
    "report": 6,
    "reproduce": 7,
    "cli": 8,
}
#: Modules directly under ``manicast`` that form the base layer.
BASE_MODULES: frozenset[str] = frozenset(
    {"conventions", "skeleton", "world", "rundirs", "device", "config_overrides", "errors", "optional_numba"}
)
#: Pairs (importer part, imported part) refused although the ranks would allow them.
FORBIDDEN: frozenset[tuple[str, str]] = frozenset({("planner", "forecast")})
#: Parts of one layer that may import each other: the offline playback and the live runtime share the
#: control-loop seam (``Arm``/``HumanSource`` interfaces, issue 10 item 4).
SIBLINGS: frozenset[tuple[str, str]] = frozenset({("sim", "runtime"), ("runtime", "sim")})
GENERATOR = "manicast.data.synth"
#: Modules outside the generator allowed to import it (tests are not under src and may).
GENERATOR_USERS: frozenset[str] = frozenset({"manicast.reproduce.data", "manicast.cli.data_synth"})

#: Known violations, (importer module, imported module) -> why it is still here.
KNOWN: dict[tuple[str, str], str] = {}


def module_name(path: Path) -> str:
    """``src/manicast/a/b.py`` -> ``manicast.a.b`` (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path) -> set[str]:
    """Every ``manicast`` module that ``path`` imports (relative imports resolved)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
    return {m for m in found if m == "manicast" or m.startswith("manicast.")}


def part(module: str) -> str:
    """The layer part of a module: ``base``, or the first name under ``manicast`` (``__main__``: cli)."""
    names = module.split(".")
    if len(names) == 1 or names[1] in BASE_MODULES:
        return "base"
    return "cli" if names[1] == "__main__" else names[1]


def is_generator(module: str) -> bool:
    """True for ``manicast.data.synth`` and its modules."""
    return module == GENERATOR or module.startswith(GENERATOR + ".")


def violation(importer: str, imported: str) -> str | None:
    """Why ``importer`` may not import ``imported``; None when it may."""
    if is_generator(imported) and not is_generator(importer) and importer not in GENERATOR_USERS:
        return "imports the generator"
    a, b = part(importer), part(imported)
    if a == b or (a, b) in SIBLINGS:
        return None
    if a not in RANK or b not in RANK:
        return f"part {a if a not in RANK else b!r} has no layer in RANK"
    if (a, b) in FORBIDDEN:
        return f"{a} never imports {b}"
    if RANK[b] >= RANK[a]:
        return f"{a} (layer {RANK[a]}) imports {b} (layer {RANK[b]}): imports go only downward"
    return None


def all_edges() -> list[tuple[str, str]]:
    """Every (importer, imported) pair of ``src/manicast``."""
    return sorted(
        (module_name(path), target)
        for path in (SRC / "manicast").rglob("*.py")
        for target in imported_modules(path)
    )


def test_every_import_goes_downward():
    bad = [
        f"{a} -> {b}: {why}"
        for a, b in all_edges()
        if (why := violation(a, b)) is not None and (a, b) not in KNOWN
    ]
    assert not bad, "imports against the layering (issue 10):\n" + "\n".join(bad)


def test_known_violations_still_occur():
    edges = set(all_edges())
    gone = [f"{a} -> {b}" for a, b in KNOWN if (a, b) not in edges or violation(a, b) is None]
    assert not gone, "fixed: remove these entries from KNOWN:\n" + "\n".join(gone)


def test_every_part_has_a_layer():
    parts = {p.name for p in (SRC / "manicast").iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert parts <= set(RANK), f"packages without a layer: {sorted(parts - set(RANK))}"


@pytest.mark.parametrize(
    ("importer", "imported", "expected"),
    [
        ("manicast.planner.mpc", "manicast.robot.kinematics", None),
        ("manicast.robot.kinematics", "manicast.planner.mpc", "imports go only downward"),
        ("manicast.planner.mpc", "manicast.forecast.registry", "planner never imports forecast"),
        ("manicast.forecast.training.loop", "manicast.robot.kinematics", "imports go only downward"),
        ("manicast.sim.rollout", "manicast.data.synth.generate", "imports the generator"),
        ("manicast.reproduce.data", "manicast.data.synth.generate", None),
        ("manicast.data.synth.tasks", "manicast.data.episode", None),
        ("manicast.data.windows", "manicast.device", None),
        ("manicast.device", "manicast.data.windows", "imports go only downward"),
        ("manicast.sim.arm", "manicast.runtime.interfaces", None),
        ("manicast.runtime.view", "manicast.report.figures", "imports go only downward"),
    ],
)
def test_the_rule_itself(importer, imported, expected):
    why = violation(importer, imported)
    assert (why is None) if expected is None else (why is not None and expected in why)


def test_relative_imports_are_resolved(tmp_path, monkeypatch):
    pkg = tmp_path / "manicast" / "planner"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("from .mpc import ArmMPC\n", encoding="utf-8")
    (pkg / "mpc.py").write_text("from ..robot import kinematics\nimport manicast.tasks\n", encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "SRC", tmp_path)
    assert imported_modules(pkg / "__init__.py") == {"manicast.planner.mpc"}
    assert imported_modules(pkg / "mpc.py") == {"manicast.robot", "manicast.tasks"}
