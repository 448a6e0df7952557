"""Shared fixtures: one symbolic model, one reference gait and one controller per test session, the paper's walkers
(built once per session: their compiled engine costs seconds to build; the tests walk them, never change them), a
seeded rng."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import workbench as wb
from workbench.model.control import Controller
from workbench.walk.compiled.fastwalk import FastWalk
from workbench.walk.options import SimOptions
from workbench.walk.walker import Walker


@pytest.fixture(scope="session")
def biped() -> wb.Biped:
    return wb.Biped()


@pytest.fixture(scope="session")
def gait() -> wb.Gait:
    return wb.Gait()


@pytest.fixture(scope="session")
def controller(gait, biped) -> Controller:
    return Controller(gait, biped)


@pytest.fixture(scope="session")
def walker() -> Walker:
    """The paper's walker, its compiled engine built here (a fallback to CVODES warns once, as it would anywhere)."""
    w = Walker()
    w.engine("compiled")
    return w


@pytest.fixture(scope="session")
def cvodes_walker() -> Walker:
    return Walker(options=SimOptions(method="cvodes"))


@pytest.fixture(scope="session")
def pinned_walker() -> Walker:
    """The paper's walker with the stance foot pinned (its engines built on first use)."""
    return Walker(options=SimOptions(pinned=True))


@pytest.fixture(scope="session")
def engines(walker, cvodes_walker) -> tuple[Walker, Walker]:
    """(compiled, CVODES) walkers of the paper's robot, for the engine-agreement tests."""
    # a silent fallback to CVODES would make every comparison vacuous: both engines must be the real ones
    assert isinstance(walker.engine("compiled"), FastWalk), "the compiled engine fell back to CVODES"
    return walker, cvodes_walker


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


@functools.cache
def paper_verification_quick():
    """``verify_gains`` of the paper's gains at the quick scale, made once per session (about 20 s) and shared by
    the verification's tests, its result factory and the robust study's tests; never changed by them."""
    from workbench.analysis.verify import verify_gains
    from workbench.model.control import SurfaceGains

    return verify_gains(SurfaceGains.paper(), scale="quick")
