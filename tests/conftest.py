"""Shared fixtures of the core test suite (kept small on purpose).

The independent reference implementation (from docs/method.md) used to check the kernel lives
in ``tests/test_kernel.py`` (it is the test's own oracle, not a fixture).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from flexjoint import PlantParams


@pytest.fixture(scope="session")
def spec_paper_values() -> dict[str, object]:
    """The paper's tuned values, typed from docs/method.md §4.5 (not read from the preset)."""
    return {
        "kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636,
        "flr1": {"kp": (15.27, -11.61), "kd": (0.1, -3.228)},
        "flr2": {"kp": (2.997, -16.94), "kd": (0.9537, -0.1)},
        "kp": 117.0, "kd": 29.99,
    }


@pytest.fixture(scope="session")
def perturbed_plant() -> PlantParams:
    """A plant with every parameter moved away from the paper's value."""
    return PlantParams(g=9.81, m=1.4, l=0.35, I_l=0.8, I_m=0.37, k=120.0, mu=0.25)


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One ``flexjoint reproduce --quick`` run shared by the tests that read its output."""
    from flexjoint.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "out"
    assert main(["reproduce", "--quick", "--output", str(out), "--no-progress"]) == 0
    return out


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Send every test reading the shared ``reproduce --quick`` run to one xdist worker (it runs once)."""
    for item in items:
        if "quick_run" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("reproduce"))
