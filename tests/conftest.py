"""Fixtures shared by the test modules.

Scenarios: `two_towns_path` / `two_towns` (missions/two_towns.yaml as
bundled, coverage margin 200 m) and `scenario`, the fixed-plan scenario the
flight tests fly (two_towns with ``coverage_margin_m = 0``, see
fixed_plan.py).  A module that needs another scenario under the name
`scenario` defines its own fixture, which overrides this one there.

ArduPlane SITL flights (testkit/arduplane.py) fly in the background from the
end of collection on, beside the other tests, which run first.

Files beside the project: `shared_dir` is the ``shared`` folder next to the
repository (the ArduPilot SITL, test corpora), `mission_corpus` the ArduPilot
mission files in it; a test that asks for them is skipped, with the reason,
when they are not there.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mavplan.scenario.load import load_scenario
from mavplan.scenario.types import Scenario
from testkit import arduplane

from fixed_plan import fixed_plan_scenario  # tests/fixed_plan.py

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
# ../shared next to the checkout; a worktree one folder deeper finds it one level up (as testkit/arduplane.py)
SHARED = next((d for d in (ROOT.parent / "shared", ROOT.parents[1] / "shared") if d.is_dir()), ROOT.parent / "shared")
MISSION_CORPUS = ("testdata", "ardupilot-missions")


@pytest.fixture(scope="session")
def two_towns_path() -> Path:
    """missions/two_towns.yaml."""
    return MISSIONS / "two_towns.yaml"


@pytest.fixture(scope="session")
def two_towns(two_towns_path) -> Scenario:
    """The bundled two_towns scenario, loaded (a frozen value: safe to share)."""
    return load_scenario(two_towns_path)


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    """The scenario of the fixed plan the flight tests fly (two_towns, no coverage margin)."""
    return fixed_plan_scenario()


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The ``shared`` folder beside the repository; skips the test when it is absent."""
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} not found (the shared folder lives beside the project, not in it)")
    return SHARED


@pytest.fixture(scope="session")
def mission_corpus(shared_dir) -> list[Path]:
    """The ArduPilot mission corpus (.txt, .waypoints files), sorted; skips when absent."""
    corpus = shared_dir.joinpath(*MISSION_CORPUS)
    if not corpus.is_dir():
        pytest.skip(f"ArduPilot mission corpus not found at {corpus} (it lives beside the project, not in it)")
    return sorted(p for p in corpus.iterdir() if p.suffix in (".txt", ".waypoints"))


def pytest_collection_modifyitems(config, items) -> None:
    """The ArduPlane tests last (in their order): their flights fly beside the tests before them."""
    items.sort(key=lambda item: item.get_closest_marker("arduplane") is not None)


def pytest_collection_finish(session) -> None:
    """Start the flights the selected ArduPlane tests' fixtures need (a module's BACKGROUND)."""
    if arduplane.skip_reason() is not None:
        return
    for item in session.items:
        if item.get_closest_marker("arduplane") is None:
            continue
        background = getattr(item.module, "BACKGROUND", {})
        for name in item.fixturenames:
            for flight in background.get(name, ()):
                arduplane.in_background(flight)


def pytest_sessionfinish(session, exitstatus) -> None:
    arduplane.shutdown()
