"""Fixtures shared by the tests: ``router`` (an insecure ``infrastructure.roadside.router`` on a
free loopback port, stopped after the test), ``module_router`` (the same, once per module),
``port`` (a free port). Helpers are in :mod:`tests.helpers`.

The signal plans the tests' scenarios tune (``tests/data/signal_plans``, written by a run of the
suite on an empty cache; each file is named by its :func:`plan_key`, which covers the tuner's
``PLAN_VERSION``, so a plan of an older tuner is never read) are copied into a per-run cache
that ``$KV2X_PLAN_CACHE_DIR`` names (unless the user set it): a fresh machine does not tune them
again (about 7 minutes of CPU), and the suite never writes into the user's cache. The tuning
itself is tested on empty caches of its own (``tests/simulator_bridge/baselines``).

Hypothesis runs without its per-example deadline (200 ms by default): the tests check what a
function returns, never how fast (speed lives in ``bench/``), and on a loaded two-core host
one example of a property test can take longer than that without anything being wrong."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

from tests.helpers import RouterProc, free_port

settings.register_profile("kv2x", deadline=None)
settings.load_profile("kv2x")

#: ``simulator_bridge.runs.tune_baseline.PLAN_CACHE_ENV`` (tested equal; not imported here, so
#: that collecting the tests imports no simulator)
PLAN_CACHE_ENV = "KV2X_PLAN_CACHE_DIR"
TEST_PLANS = Path(__file__).parent / "data" / "signal_plans"
_OWN_PLAN_CACHE: list[Path] = []


def pytest_configure(config: pytest.Config) -> None:
    """A per-run signal plan cache holding :data:`TEST_PLANS` (module note); made by the first
    process (pytest-xdist's workers inherit the variable and share it)."""
    if os.environ.get(PLAN_CACHE_ENV):
        return
    cache = Path(tempfile.mkdtemp(prefix="kv2x-test-plans-"))
    for plan in sorted(TEST_PLANS.glob("*.json")):
        shutil.copy2(plan, cache / plan.name)
    os.environ[PLAN_CACHE_ENV] = str(cache)
    _OWN_PLAN_CACHE.append(cache)


def pytest_unconfigure(config: pytest.Config) -> None:
    """Remove the cache :func:`pytest_configure` made (in the process that made it)."""
    while _OWN_PLAN_CACHE:
        cache = _OWN_PLAN_CACHE.pop()
        shutil.rmtree(cache, ignore_errors=True)
        if os.environ.get(PLAN_CACHE_ENV) == str(cache):
            del os.environ[PLAN_CACHE_ENV]


@pytest.fixture
def router() -> Iterator[RouterProc]:
    """A router for one test."""
    with RouterProc() as r:
        yield r


@pytest.fixture(scope="module")
def module_router() -> Iterator[RouterProc]:
    """A router shared by the tests of one module."""
    with RouterProc() as r:
        yield r


@pytest.fixture
def port() -> int:
    """A free loopback port."""
    return free_port()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under pytest-xdist (``-n 2 --dist loadgroup``, the README's test command): one group per
    test file, so a module-scoped fixture (a shared simulation, a router) is built once, on one
    worker; and one group for every file with a ``network`` test (routers, agents and plants
    as child processes, with deadlines), so two of those never run at once on CI's two cores."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    networked = {
        item.nodeid.split("::")[0] for item in items if item.get_closest_marker("network")
    }
    for item in items:
        file = item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group("network" if file in networked else file))
