"""Shared fixtures: one symbolic model, one reference gait and one controller per test session, a seeded rng."""

from __future__ import annotations

import numpy as np
import pytest

import workbench as wb
from workbench.model.control import Controller


@pytest.fixture(scope="session")
def biped() -> wb.Biped:
    return wb.Biped()


@pytest.fixture(scope="session")
def gait() -> wb.Gait:
    return wb.Gait()


@pytest.fixture(scope="session")
def controller(gait, biped) -> Controller:
    return Controller(gait, biped)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


def vec(x) -> np.ndarray:
    """A casadi DM (or anything array-like) as a flat float numpy array."""
    return np.array(x, dtype=float).ravel()


def random_state(rng: np.random.Generator, n: int | None = None, q_scale: float = 1.0, dq_scale: float = 2.0):
    """Random configurations (uniform in +-q_scale rad) and velocities (normal, dq_scale rad/s)."""
    shape = (5,) if n is None else (n, 5)
    return rng.uniform(-q_scale, q_scale, shape), dq_scale * rng.standard_normal(shape)
