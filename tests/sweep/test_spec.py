"""Sweep specs: every malformed spec is one line naming its key, exit 2, before anything is written (no --out
folder); ``push.sign`` is +1 or -1 only; distributions only on real-valued fields; a vector field's values are one
shape; integers that overflow and float ranges that overflow are refused; a sweep has at least one axis."""

from __future__ import annotations

import pytest

from workbench.cli import main
from workbench.core.errors import ConfigError, ParameterError
from workbench.sweep.spec import build_table, parse_spec

_HEAD = "steps = 2\n[push]\nstep = 1\n"
_RANDOM = 'kind = "random"\nsamples = 2\n'
_BIG = "1" + "0" * 400  # a 400-digit integer


def _grid(axes: str, sweep: str = "") -> str:
    return f"{_HEAD}[sweep]\n{sweep}[sweep.axes]\n{axes}\n"


def _base(tables: str) -> str:
    return f"{_HEAD}{tables}\n[sweep]\n[sweep.axes]\n\"push.torque\" = [1.0]\n"


# (id, spec text, what the one-line message must name)
MALFORMED = [
    ("sign-string", _grid('"push.sign" = ["x"]'), "push.sign"),
    ("sign-nested", _grid('"push.sign" = [[1]]'), "push.sign"),
    ("sign-true", _grid('"push.sign" = [true]'), "push.sign"),
    ("sign-3", _grid('"push.sign" = [3]'), "push.sign"),
    ("sign-0", _grid('"push.sign" = [1, 0]'), "push.sign"),
    ("sign-1.5", _grid('"push.sign" = [1.5]'), "push.sign"),
    ("sign-base-3", _HEAD + 'sign = 3\n[sweep]\n[sweep.axes]\n"push.torque" = [1.0]\n', "sign"),
    ("factor-method", _grid('"options.method" = {factor = [0.9, 1.1]}', _RANDOM), "options.method"),
    ("factor-robust-gain", _grid('"controller.robust_gain" = {factor = [0.9, 1.1]}', _RANDOM),
     "controller.robust_gain"),
    ("factor-sign", _grid('"push.sign" = {factor = [0.9, 1.1]}', _RANDOM), "push.sign"),
    ("factor-int-field", _grid('"push.step" = {factor = [0.9, 1.1]}', _RANDOM), "push.step"),
    ("factor-vector-field", _grid('"gains.lam_a" = {factor = [0.9, 1.1]}', _RANDOM), "gains.lam_a"),
    ("factor-base-none", _grid('"options.rtol" = {factor = [0.9, 1.1]}', _RANDOM), "options.rtol"),
    ("factor-base-zero", _grid('"gains.F0" = {factor = [0.9, 1.1]}', _RANDOM), "gains.F0"),
    ("factor-overflow", _base("[gains]\nF0 = 1500.0").replace('"push.torque" = [1.0]',
                                                              '"gains.F0" = {factor = [1.0, 1e306]}')
     .replace("[sweep]\n", "[sweep]\n" + _RANDOM), "gains.F0"),
    ("uniform-bool", _grid('"options.pinned" = {uniform = [0.0, 1.0]}', _RANDOM), "options.pinned"),
    ("uniform-int", _grid('"push.step" = {uniform = [1.0, 3.0]}', _RANDOM), "push.step"),
    ("uniform-overflow", _grid('"push.torque" = {uniform = [-1.7e308, 1.7e308]}', _RANDOM), "push.torque"),
    ("linspace-int-field", _grid('"push.step" = {start = 1, stop = 3, num = 3}'), "push.step"),
    ("linspace-overflow", _grid('"push.start" = {start = -1.7e308, stop = 1.7e308, num = 3}'), "push.start"),
    ("vector-mixed-shapes", _grid('"gains.lam_a" = [35.0, [35.0, 7.0, 7.0, 7.0]]'), "gains.lam_a"),
    ("vector-mixed-random", _grid('"gains.lam_a" = [35.0, [35.0, 7.0, 7.0, 7.0]]', _RANDOM), "gains.lam_a"),
    ("vector-two-lengths", _grid('"gains.lam0" = [[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0, 5.0]]'), "gains.lam0"),
    ("vector-short", _grid('"gains.lam_a" = [[35.0, 7.0, 7.0]]'), "gains.lam_a"),
    ("vector-nested", _grid('"gains.lam_a" = [[35.0, [7.0], 7.0, 7.0]]'), "gains.lam_a"),
    ("scalar-given-a-list", _grid('"push.torque" = [[1.0, 2.0]]'), "push.torque"),
    ("axes-empty", _grid(""), "[sweep.axes]"),
    ("axes-missing", _HEAD + "[sweep]\nlast = 1\n", "[sweep.axes]"),
    ("axes-not-a-table", _HEAD + "[sweep]\naxes = [1, 2]\n", "[sweep.axes]"),
    ("float-limit-1e300", _grid('"push.torque" = [1e300]'), "push.torque"),
    ("float-limit-base", _base("[gains]\nF0 = 1e300"), "F0"),
    ("float-inf-base", _base("[gains]\nF0 = inf"), "F0"),
    ("big-int-axis", _grid(f'"push.torque" = [{_BIG}]'), "push.torque"),
    ("big-int-int-axis", _grid(f'"push.step" = [{_BIG}]'), "push.step"),
    ("big-int-vector-entry", _grid(f'"gains.lam_a" = [[{_BIG}, 7.0, 7.0, 7.0]]'), "gains.lam_a"),
    ("big-int-base", _base(f"[gait]\nstep_length = {_BIG}"), "step_length"),
    ("big-int-steps", _grid('"push.torque" = [1.0]').replace("steps = 2", f"steps = {_BIG}"), "steps"),
    ("big-int-seed", _grid('"push.torque" = {uniform = [0.0, 1.0]}', _RANDOM + f"seed = {_BIG}\n"), "seed"),
    ("big-int-linspace-end", _grid(f'"push.start" = {{start = 0, stop = {_BIG}, num = 2}}'), "push.start"),
    ("big-int-linspace-num", _grid(f'"push.start" = {{start = 0.0, stop = 1.0, num = {_BIG}}}'), "push.start"),
    ("big-int-uniform", _grid(f'"push.torque" = {{uniform = [0, {_BIG}]}}', _RANDOM), "push.torque"),
    ("big-int-chunk", _grid('"push.torque" = [1.0]', f"chunk = {_BIG}\n"), "chunk"),
    ("axis-string", _grid('"push.torque" = "abc"'), "push.torque"),
    ("axis-mixed-types", _grid('"push.torque" = [1.0, "a"]'), "push.torque"),
    ("axis-bool-as-int", _grid('"options.pinned" = [true, 1]'), "options.pinned"),
    ("axis-unknown-field", _grid('"push.torqe" = [1.0]'), "push.torqe"),
    ("axis-no-table", _grid('"torque" = [1.0]'), "torque"),
    ("random-two-distributions", _grid('"push.torque" = {uniform = [0.0, 1.0], factor = [1.0, 2.0]}', _RANDOM),
     "push.torque"),
    ("random-empty-list", _grid('"push.torque" = []', _RANDOM), "push.torque"),
    ("loguniform-nonpositive", _grid('"push.torque" = {loguniform = [0.0, 1.0]}', _RANDOM), "push.torque"),
    ("kind-not-a-string", _grid('"push.torque" = [1.0]', "kind = 3\n"), "kind"),
    ("measures-bad", _grid('"push.torque" = [1.0]', 'measures = ["walk", 3]\n'), "measures"),
]


@pytest.mark.parametrize("text, key", [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED])
def test_a_malformed_spec_is_one_line_naming_the_key_and_writes_nothing(tmp_path, capsys, text, key):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    code = main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--quiet"])
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert code == 2, (code, err)
    assert err.startswith("workbench: error:") and len(err.splitlines()) == 1, err
    assert key in err, f"the message does not name {key}: {err}"
    assert "Traceback" not in captured.err and len(err) < 400, err
    assert not out.exists(), "a refused spec created --out"


def test_push_sign_is_plus_or_minus_one_and_sets_the_torque_sign():
    assert build_table("push", {"torque": 300.0, "sign": -1}, "[push]").torque == -300.0
    assert build_table("push", {"torque": -300.0, "sign": 1.0}, "[push]").torque == 300.0
    for bad, cls in ((True, ConfigError), ("x", ConfigError), ([1], ConfigError), (3, ParameterError),
                     (-1.5, ParameterError)):
        with pytest.raises(cls, match="sign"):
            build_table("push", {"torque": 300.0, "sign": bad}, "[push]")


def test_well_formed_values_at_the_edges_are_accepted():
    spec = parse_spec({"steps": 2, "gains": {"F0": 1500.0},
                       "sweep": {"kind": "random", "samples": 3, "seed": 2**63 - 1,
                                 "axes": {"gains.F0": {"factor": [0.5, 1.5]}, "gains.lam0": {"uniform": [1.0, 2.0]},
                                          "push.sign": [1, -1], "options.rtol": [1e-8, 1e-6]}}})
    assert len(spec) == 3 and all(750.0 <= p["gains.F0"] <= 2250.0 for p in spec.points())
    grid = parse_spec({"steps": 2, "sweep": {"axes": {"gains.lam_a": [[35.0, 7.0, 7.0, 7.0], [30, 6, 6, 6]],
                                                      "gains.eta": [40.0, 41]}}})
    assert len(grid) == 4
