"""The packed vectors are laid out once (workbench/core/layout.py): blocks tile their vector, Python slices and C
offsets agree, the compiled driver was built from the same layout, and no module slices a gain vector by hand."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import workbench
from workbench.core import layout as L
from workbench.model.control import SurfaceGains

ALL = [v for v in vars(L).values() if isinstance(v, L.Layout)]


@pytest.mark.parametrize("lay", ALL, ids=lambda x: x.name)
def test_blocks_tile_the_vector(lay):
    covered = np.zeros(lay.size, dtype=int)
    for name in lay.names:
        covered[lay[name]] += 1
        assert lay.width(name) == lay[name].stop - lay[name].start
    assert np.all(covered == 1), f"{lay.name}: blocks overlap or leave gaps"


@given(st.lists(st.floats(-1e3, 1e3), min_size=21, max_size=21))
def test_gains_split_matches_the_dataclass(v):
    v = np.abs(np.array(v)) + 1e-3  # positive: valid gains
    g = SurfaceGains.from_vector(v, check_sign=False)
    parts = L.GAINS.split(v)
    for name in L.GAINS.names:
        assert np.allclose(np.atleast_1d(getattr(g, name)), np.atleast_1d(parts[name]))
    assert np.array_equal(g.as_vector(), v)
    sym = ca.SX.sym("g", L.GAINS.size)
    assert ca.is_equal(L.GAINS.part(sym, "phi")[0], sym[16])  # casadi vectors slice the same way


def test_c_header_carries_every_offset():
    header = L.driver_header()
    for lay, prefix in ((L.SAMPLE, "SMP"), (L.STEP, "STP"), (L.SCUFF, "SCF"), (L.INFO, "INF"), (L.GAINS, "G"),
                        (L.EVENTS, "EV"), (L.DISTURBANCE, "DST"), (L.PLANT, "PL"), (L.THETA, "TH"),
                        (L.COUNTS, "CNT")):
        for name in lay.names:
            assert f"#define {prefix}_{name.upper()} {lay.offset(name)}\n" in header
        assert f"#define {prefix}_W {lay.size}\n" in header
    for i, name in enumerate(L.DRIVER_OPTIONS):
        assert f"#define O_{name.upper()} {i}\n" in header


def test_driver_source_has_no_layout_of_its_own():
    """The ABI is written once: the driver takes every width, offset and code from the generated header."""
    src = resources.files("workbench.walk.compiled").joinpath("csrc", "fastwalk_driver.c").read_text()
    assert '#include "fastwalk_layout.h"' in src
    for pattern in (r"#define\s+(NX|NQ|NR|NEV|ABI_VERSION|\w+_W)\b", r"enum\s*\{\s*O_", r"enum\s*\{\s*S_",
                    r"\b(row|info|push|counts|ev|evs|evi)\[\d+\]", r"\brow \+ \d+"):
        found = re.findall(pattern, src)
        assert not found, f"the driver hard-codes {pattern}: {found}"


@pytest.mark.codegen
def test_compiled_driver_reports_the_layout(walker):
    from workbench.walk.compiled.fastwalk import _LAYOUT_CHECK

    fw = walker._fast_walk()
    assert fw.compiled_layout() == _LAYOUT_CHECK


def test_no_hand_slicing_of_packed_vectors():
    """grep: gain blocks ([0:4], [4:8], ...), the gain count and state halves are sliced only in layout.py."""
    root = Path(workbench.__file__).parent
    bad = re.compile(r"\[(0:4|4:8|8:12|12:16|16:20)\]|\bg\[16|\bgains\[\d|\[:5\], \w+\[5:\]|\.q\[[^,\]]*, 4\]")
    offenders = []
    for path in sorted(root.rglob("*.py")):
        if path.name == "layout.py":
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if bad.search(line):
                offenders.append(f"{path.name}:{n}: {line.strip()}")
    assert not offenders, "\n".join(offenders)
