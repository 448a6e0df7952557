"""Honest push accounting: a push that never acted (a zero or negligible couple, a step the walk never reached, an
onset after that step's touchdown, a walk that ended before it) is said to have never acted, in the walk's summary,
`workbench simulate`'s output, a sweep's row and reproduce's records, and is never "recovered"."""

from __future__ import annotations

import re
from dataclasses import fields, replace

import numpy as np
import pytest

from workbench.analysis.push import push_applied, recovery
from workbench.cli import main
from workbench.report.reproduce import _recovery_fields
from workbench.sweep.evaluate import COLUMNS, _empty_row, row_of_walk
from workbench.walk.options import PUSH_TORQUE_MIN, PushParams
from workbench.walk.results import StepRecords

PUSH = PushParams.paper()  # 700 N m, 0.02 s, step 4, 0.1 s in
LIMIT = 5.13


@pytest.fixture(scope="module")
def walks(walker):
    """Six-step walks: pushed by the paper's push, by nothing, by 1e-9 N m, and with the onset after touchdown."""
    return {name: walker.walk(6, None, push) for name, push in {
        "pushed": PUSH, "zero": replace(PUSH, torque=0.0), "tiny": replace(PUSH, torque=1e-9),
        "late": replace(PUSH, start=10.0), "beyond": replace(PUSH, step=9)}.items()}


def test_threshold():
    assert not replace(PUSH, torque=0.0).acts and not replace(PUSH, torque=-1e-9).acts
    assert replace(PUSH, torque=PUSH_TORQUE_MIN).acts and replace(PUSH, torque=-1.0).acts


@pytest.mark.parametrize("name, why", [
    ("zero", r"couple 0 N m is below PUSH_TORQUE_MIN"),
    ("tiny", r"couple 1e-09 N m is below PUSH_TORQUE_MIN"),
    ("late", r"due 10 s into step 4 but that step touched down 0\.\d+ s into it"),
    ("beyond", r"due in step 9, beyond the 6 steps walked"),
])
def test_a_push_that_never_acted_is_never_recovered(walks, name, why):
    r = walks[name]
    push = PushParams(**r.meta["push"])
    assert r.success and not push_applied(r, push)
    applied, reason = r.push_outcome()
    assert applied is False and re.search(why, reason), reason
    assert recovery(r, push, LIMIT) == (False, None)
    s = r.summary()
    assert s["push_applied"] is False and s["push_never_acted"] == reason
    assert "the push never acted" in r.report()
    fields = _recovery_fields(r, push, LIMIT)
    assert fields == {"applied": False, "push_never_acted": reason, "recovered": None, "steps_to_recover": None}


def test_a_push_that_acted(walks):
    r = walks["pushed"]
    assert push_applied(r, PUSH) and r.push_outcome() == (True, "")
    assert r.summary()["push_applied"] is True and "push_never_acted" not in r.summary()
    assert _recovery_fields(r, PUSH, LIMIT)["applied"] is True


def test_no_push_no_entry(walker):
    r = walker.walk(2)
    assert r.push_outcome() == (None, "") and "push_applied" not in r.summary()


def _first_steps(steps: StepRecords, k: int) -> StepRecords:
    return StepRecords(**{f.name: getattr(steps, f.name)[:k] for f in fields(StepRecords)})


def test_walk_ended_early(walks):
    """A walk that fell in step 3 never saw a push due in step 4; one that fell in step 4 before the onset neither."""
    r = walks["pushed"]
    cut = r.step <= 3
    fell = replace(r, status="fell", t=r.t[cut], t_step=r.t_step[cut], step=r.step[cut], steps=_first_steps(r.steps, 2))
    applied, why = fell.push_outcome(PUSH)
    assert applied is False and "ended early, in step 3 (fell)" in why
    in4 = (r.step <= 3) | ((r.step == 4) & (r.t_step < 0.05))
    early = replace(r, status="fell", t=r.t[in4], t_step=r.t_step[in4], step=r.step[in4],
                    steps=_first_steps(r.steps, 3))
    applied, why = early.push_outcome(PUSH)
    assert applied is False and "that step ended" in why
    # without samples, judged from the step records and the engine's end time alike
    empty = np.zeros(0)
    bare = replace(early, t=empty, t_step=empty, step=empty.astype(int),
                   engine={"t_end": float(r.steps.touchdown_time[2]) + 0.05})
    assert bare.push_outcome(PUSH)[0] is False
    bare = replace(bare, engine={"t_end": float(r.steps.touchdown_time[2]) + 0.15})
    assert bare.push_outcome(PUSH)[0] is True


def test_sweep_row(walks):
    assert "push_applied" in COLUMNS
    row = row_of_walk(_empty_row(0, 6), walks["zero"], replace(PUSH, torque=0.0), 2, LIMIT)
    assert row["push_applied"] is False and row["recovered"] is None and row["steps_to_recover"] is None
    assert row["limit_torso_deg"] == LIMIT
    row = row_of_walk(_empty_row(0, 6), walks["pushed"], PUSH, 2, LIMIT)
    assert row["push_applied"] is True and isinstance(row["recovered"], bool)
    row = row_of_walk(_empty_row(0, 6), walks["pushed"], None, 2, None)
    assert row["push_applied"] is None and row["recovered"] is None


@pytest.mark.parametrize("push_toml, why", [
    ("step = 9", "it was due in step 9, beyond the 3 steps walked"),
    ("step = 3\nstart = 1e300", "it was due 1e+300 s into step 3 but that step touched down"),
    ("torque = 0.0", "its couple 0 N m is below PUSH_TORQUE_MIN"),
])
def test_simulate_says_the_push_never_acted(tmp_path, capsys, push_toml, why):
    """Printed in the summary and on a line of its own; the walk completed, so exit 0."""
    cfg = tmp_path / "walk.toml"
    cfg.write_text(f"steps = 3\n[push]\n{push_toml}\n")
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert '"push_applied": false' in out and f"the push never acted: {why}" in out, out


def test_envelope_map_class():
    from workbench.plots.envelopes import push_class

    assert push_class({"recovered": None, "status": "completed", "push_applied": False}) == "push never acted"
    assert push_class({"recovered": False, "status": "completed", "push_applied": True}) == "completed, not settled"
    assert push_class({"recovered": False, "status": "completed"}) == "completed, not settled"  # older tables
