"""Fixtures of the multibody tests (helpers live in helpers.py)."""

from __future__ import annotations

import pytest

import ornithopter as orn

from .helpers import chain_vehicle


@pytest.fixture(scope="session")
def default_sys() -> orn.MultibodySystem:
    return orn.MultibodySystem(orn.load_vehicle())


@pytest.fixture(scope="session")
def chain_sys() -> orn.MultibodySystem:
    return orn.MultibodySystem(chain_vehicle(1))
