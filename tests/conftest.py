"""Fixtures shared by the tests: ``router`` (an insecure ``infrastructure.roadside.router`` on a
free loopback port, stopped after the test), ``module_router`` (the same, once per module),
``port`` (a free port). Helpers are in :mod:`tests.helpers`.

Hypothesis runs without its per-example deadline (200 ms by default): the tests check what a
function returns, never how fast (speed lives in ``bench/``), and on a loaded two-core host
one example of a property test can take longer than that without anything being wrong."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from hypothesis import settings

from tests.helpers import RouterProc, free_port

settings.register_profile("kv2x", deadline=None)
settings.load_profile("kv2x")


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
