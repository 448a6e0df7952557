"""The MuJoCo study (``report.mujoco_study``) on a tiny configuration: the folder is one set, its README is rendered
from summary.json alone and shows the summary's numbers; the measures on known series; the worker pool gives the
inline results and leaves no process behind, on success and on a failing walk; and the physics the stiffness
sweep rests on: a stiffer contact brings MuJoCo's step length closer to the rigid model's."""

from __future__ import annotations

import copy
import json
import multiprocessing
from types import SimpleNamespace

import numpy as np
import pytest

from workbench.core.fileio import read_manifest
from workbench.model.control import SurfaceGains
from workbench.report import mujoco_study as ms

pytest.importorskip("mujoco", reason="the MuJoCo engine needs the `mujoco` extra: pip install -e '.[mujoco]'")
pytestmark = pytest.mark.codegen


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("mujoco")
    lines = []
    summary = ms.mujoco_study(out, progress=lambda p: lines.append(str(p)), scale="tiny", summary_path=None,
                              robust_path=None, workers=1)
    return out, summary, lines


def _table(readme: str, header: str) -> list[list[str]]:
    block = readme.split(header, 1)[1].split("\n\n", 1)[0]
    return [[c.strip() for c in r.strip().strip("|").split(" | ")] for r in block.splitlines()[2:]]


def test_the_folder_is_one_set_and_the_readme_is_the_summary(study):
    out, summary, lines = study
    assert set(read_manifest(out)) == set(ms.OUTPUT_FILES)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == summary
    assert (out / "README.md").read_text() == ms.render_readme(on_disk)
    assert lines[0].endswith("dearest first") and all("steps" in x for x in lines[1:])  # then one line per walk
    assert len(lines) == int(lines[0].split()[0]) + 1
    cfg = ms.SCALES["tiny"]
    assert summary["config"]["rates"] == list(cfg.rates) and list(summary["comparison"]) == ["paper"]
    for block in summary["rates"].values():
        assert [r["rate_hz"] for r in block["rows"]] == list(cfg.rates)
    assert [r["timeconst_s"] for r in summary["stiffness"]["rows"]] == list(cfg.timeconsts)
    assert len(summary["push_study"]["rows"]) == 4 and len(summary["rigid_sampled"]["F0_0"]) == 1


def test_the_readme_shows_the_summarys_numbers(study):
    _, summary, _ = study
    fixture = copy.deepcopy(summary)
    w = fixture["comparison"]["paper"]["mujoco"]
    w["step_time_s"], w["step_length_m"], w["mean_torso_deg"] = 0.123456, 0.654321, 7.77777
    w["peak_torque_Nm"], w["min_grf_vertical_N"] = [1.0, 2.0, 3.0, 4.0], 99.4
    fixture["rates"]["F0_0"]["lowest"]["walked"] = 2000.0
    fixture["wall_time_s"] = 600.0
    readme = ms.render_readme(fixture)
    rows = _table(readme, "on MuJoCo and on the rigid model:\n\n")
    assert rows[0][:8] == ["paper (Table II)", "MuJoCo", "1 of 1", "0.1235", "0.6543", "7.778", "1, 2, 3, 4", "99"]
    lowest = _table(readme, "The lowest rates on MuJoCo:\n\n")
    assert lowest[0][2] == "2 kHz"
    assert "(10.0 min on this machine)" in readme
    r = fixture["stiffness"]["rigid"]
    stiff = _table(readme, "MuJoCo's own default is 0.02 s):\n\n")
    for row, w in zip(stiff, fixture["stiffness"]["rows"]):
        assert row[0] == f"{w['timeconst_s']:g}"
        assert row[6] == f"{1000 * (w['step_length_m'] - r['step_length_m']):+.1f}"


def test_the_layer_and_the_chatter_measures():
    # one step, one surface shown: outside, then inside, then 3 phi out; the others inside throughout
    s = np.zeros((6, 4))
    s[:, 0] = [0.05, 0.02, 0.005, 0.0, 0.03, 0.0]
    result = SimpleNamespace(t=np.arange(6.0), step=np.ones(6, int), s=s, t_step=np.arange(6.0))
    got = ms._layer(result, np.full(4, 0.01))
    assert got["layer_max"] == pytest.approx(3.0) and got["layer_inside"] == pytest.approx(3 / 4)
    result.t_step = np.array([0.0, 0.01, 0.02, 0.035, 0.04, 0.05])  # inside before LAYER_SETTLE does not count
    got = ms._layer(result, np.full(4, 0.01))
    assert got["layer_max"] == pytest.approx(3.0) and got["layer_inside"] == pytest.approx(2 / 3)
    tau = np.zeros((5, 4))
    tau[:, 1] = [0.0, 2.0, 0.0, 2.0, 50.0]
    result = SimpleNamespace(t_step=np.array([0.05, 0.1, 0.2, 0.3, 0.4]), step=np.ones(5, int), tau=tau)
    assert ms._chatter(result) == pytest.approx([0.0, 2.0, 0.0, 0.0])  # pairs inside the window only
    assert ms.lowest_rate([1, 2, 3], [False, True, True]) == 2 and ms.lowest_rate([1, 2], [True, False]) is None


def _tasks():
    g = ms._frozen_gains(SurfaceGains.paper())
    return [ms._Task("rigid", g, 1), ms._Task("mujoco", g, 1, 1000.0)]


def test_the_pool_gives_the_inline_results_and_ends_its_workers():
    tasks = _tasks()
    pooled = ms._pool_map(tasks, 1, 2, None)
    inline = ms._pool_map(tasks, 1, 1, None)
    assert not multiprocessing.active_children()
    for t in tasks:
        a, b = pooled[t], inline[t]
        assert a["steps"] == b["steps"] == 1 and a["step_length_m"] == pytest.approx(b["step_length_m"], rel=1e-12)
    bad = ms._Task("mujoco", ms._frozen_gains(SurfaceGains.paper()), 1, 2e6)  # beyond RATE_MAX: the worker raises
    with pytest.raises(Exception, match="rate"):
        ms._pool_map([bad, *tasks], 1, 2, None)
    assert not multiprocessing.active_children()


def test_a_stiffer_contact_brings_the_step_length_closer_to_the_rigid_models():
    from workbench.walk.mujoco.loop import LoopOptions, MujocoWalk
    from workbench.walk.mujoco.mjcf import ContactParams
    from workbench.walk.walker import Walker

    rigid = float(Walker().walk(1).steps.step_length[0])
    walker = MujocoWalk()
    off = {}
    for tc in (0.02, 0.001):
        r = walker.walk(1, options=LoopOptions(rate=5000, contact=ContactParams(timeconst=tc)))
        assert r.status == "completed"
        off[tc] = abs(float(r.steps.step_length[0]) - rigid)
    assert off[0.001] < 0.5 * off[0.02] and off[0.001] < 0.004  # measured: 2.1 mm at 1 ms
