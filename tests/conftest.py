"""Fixtures shared by the tests: ``router`` (an insecure ``infrastructure.roadside.router`` on a
free loopback port, stopped after the test), ``module_router`` (the same, once per module),
``port`` (a free port). Helpers are in :mod:`tests.helpers`."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.helpers import RouterProc, free_port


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
