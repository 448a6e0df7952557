"""Refactors of the house (layouts, option objects, module moves) must not move a walk: the touchdown times of the
default walk and the pinned push walk, on both engines, equal those recorded before the refactor to 1e-12 s."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.model.control import SurfaceGains
from workbench.walk.options import PushParams, SimOptions

RECORDED = json.loads((Path(__file__).parent / "data" / "touchdown_times.json").read_text())


@pytest.mark.parametrize("method", ["compiled", "cvodes"])
def test_touchdown_times_unchanged_by_refactors(method, walker):
    rec = RECORDED[method]
    # the session's walker, the engine and pinning picked per walk (as a Walker built with these options does)
    nominal = walker.walk(10, SurfaceGains.paper(), options=SimOptions(method=method))
    pushed = walker.walk(10, SurfaceGains.paper(F0=1500), PushParams(), options=SimOptions(method=method, pinned=True))
    for name, walk in (("nominal", nominal), ("push_pinned", pushed)):
        assert walk.status == rec[name]["status"], f"{method} {name}: {walk.message}"
        times = np.array(rec[name]["touchdown_time"])
        assert walk.steps.touchdown_time.shape == times.shape, f"{method} {name}: {walk.steps_completed} steps"
        err = np.max(np.abs(walk.steps.touchdown_time - times), initial=0.0)
        assert err <= 1e-12, f"{method} {name}: touchdown times moved by {err:.2e} s"
