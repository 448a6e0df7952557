"""The command line: `workbench --help` and `--version` (as `python -m workbench` and the console script), user
errors as one line with exit 2 before any work, a failed walk's exit 3, and --out as a folder or an exact name."""

from __future__ import annotations

import importlib
import json
import re
import shutil
import subprocess
import sys
import time

import pytest

import workbench as wb
from workbench import cli
from workbench.cli import main
from workbench.core.fileio import read_manifest
from workbench.walk.results import WalkResult


def _run(*args: str, exe: list[str] | None = None) -> subprocess.CompletedProcess:
    cmd = (exe or [sys.executable, "-m", "workbench"]) + list(args)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_help():
    r = _run("--help")
    assert r.returncode == 0, f"`python -m workbench --help` exited {r.returncode}: {r.stderr}"
    assert "usage: workbench" in r.stdout and "--version" in r.stdout, f"help text: {r.stdout!r}"


def test_no_command_help_says_default_none():
    """A flag whose default depends on another says so in its help; none prints argparse's "(default: None)"."""
    from workbench.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, p in sub.choices.items():
        text = p.format_help()
        assert "default: None" not in text, f"`workbench {name} --help` shows 'default: None'"


def test_version():
    r = _run("--version")
    assert r.returncode == 0, f"`python -m workbench --version` exited {r.returncode}: {r.stderr}"
    assert r.stdout.strip() == f"workbench {wb.__version__}", f"version text: {r.stdout!r}"


def test_no_arguments_prints_help(capsys):
    assert main([]) == 0
    assert "usage: workbench" in capsys.readouterr().out


def test_unknown_option_is_an_error():
    r = _run("--no-such-option")
    assert r.returncode == 2 and "unrecognized arguments" in r.stderr, f"exit {r.returncode}: {r.stderr!r}"


@pytest.mark.skipif(shutil.which("workbench") is None, reason="console script not on PATH")
def test_console_script():
    r = _run("--version", exe=[shutil.which("workbench")])
    assert r.returncode == 0 and wb.__version__ in r.stdout, f"console script: {r.returncode} {r.stderr}"


# ---------------------------------------------------------------- user errors: one line, exit 2, before the work
def _gains_file(tmp_path, text: str) -> str:
    path = tmp_path / "gains.json"
    path.write_text(text)
    return str(path)


def _toml(tmp_path, text: str) -> str:
    path = tmp_path / "walk.toml"
    path.write_text(text)
    return str(path)


USER_ERRORS = {
    "steps not a number": (lambda tmp: ["simulate", "--steps", "x"], r"--steps: 'x' is not an integer"),
    "steps negative": (lambda tmp: ["simulate", "--steps", "-3"], r"--steps: -3 must be an integer >= 1"),
    "push not finite": (lambda tmp: ["simulate", "--push", "nan"], r"--push: 'nan' must be finite"),
    "missing gains file": (lambda tmp: ["simulate", "--gains", str(tmp / "none.json")], r"none\.json"),
    "malformed gains file": (lambda tmp: ["simulate", "--gains", _gains_file(tmp, '{"lam_a": [1,')],
                             r"cannot be read as JSON"),
    "unknown gains key": (lambda tmp: ["simulate", "--gains", _gains_file(tmp, '{"gamma": 1}')], r"'gamma'"),
    "unknown TOML key": (lambda tmp: ["simulate", "--config", _toml(tmp, "steps = 3\n[gait]\nspeed = 1\n")],
                         r"unknown key\(s\) \['speed'\]"),
    "malformed TOML": (lambda tmp: ["simulate", "--config", _toml(tmp, "steps = = 3\n")], r"cannot read config"),
    "missing config": (lambda tmp: ["simulate", "--config", str(tmp / "none.toml")], r"none\.toml"),
    "unreachable gait": (lambda tmp: ["simulate", "--config", _toml(tmp, "steps = 3\n[gait]\nhip_height_mid = 2.0\n"),
                                      "--out", str(tmp / "w")], r"`hip_height_mid`=2.0 m is out of reach"),
    "simulate --out under a file": (lambda tmp: ["simulate", "--steps", "2", "--out", str(tmp / "f" / "sub")],
                                    r"not a writable folder"),
    "simulate --out a file": (lambda tmp: ["simulate", "--steps", "2", "--out", str(tmp / "f")],
                              r"exists and is not a folder"),
    "tune --out a folder": (lambda tmp: ["tune", "--out", str(tmp)], r"is a folder; give a file name"),
    "tune --out under a file": (lambda tmp: ["tune", "--out", str(tmp / "f" / "g.json")], r"is not a folder"),
    "tune robust bad onsets": (lambda tmp: ["tune", "--criterion", "robust", "--onsets", "0.1,x", "--out",
                                            str(tmp / "g.json")], r"--onsets: '0\.1,x' is not a comma-separated"),
    "tune robust spread too wide": (lambda tmp: ["tune", "--criterion", "robust", "--spread", "0.9", "--out",
                                                 str(tmp / "g.json")], r"`plant_spread`=0\.9 must be"),
    "tune robust radius above 1": (lambda tmp: ["tune", "--criterion", "robust", "--max-radius", "2", "--out",
                                                str(tmp / "g.json")], r"`max_radius`=2"),
    "tune --study without robust": (lambda tmp: ["tune", "--study", str(tmp / "s"), "--out", str(tmp / "g.json")],
                                    r"--study: only with --criterion robust \(this is orbital\)"),
    "tune robust --study without verify": (lambda tmp: ["tune", "--criterion", "robust", "--study", str(tmp / "s"),
                                                        "--no-verify", "--out", str(tmp / "g.json")],
                                           r"--study needs the verification"),
    "tune robust onset after the step": (lambda tmp: ["tune", "--criterion", "robust", "--onsets", "0.1,0.44",
                                                      "--out", str(tmp / "g.json")],
                                         r"`onsets` \[0\.44\] end at or after the gait's step time 0\.45 s"),
    "bench --out a folder": (lambda tmp: ["bench", "--out", str(tmp)], r"is a folder; give a file name"),
    "export --out a file": (lambda tmp: ["export", "--out", str(tmp / "f")], r"exists and is not a folder"),
    "export --golden-cases unbounded": (lambda tmp: ["export", "--out", str(tmp / "e"), "--golden-cases", "1000000"],
                                        r"--golden-cases: 1000000 must be an integer in 1\.\.1000"),
    "export missing gains": (lambda tmp: ["export", "--out", str(tmp / "e"), "--gains", str(tmp / "none.json")],
                             r"none\.json"),
    "reproduce push walk too short": (lambda tmp: ["reproduce", "--push-steps", "1", "--out", str(tmp / "r")],
                                      r"--push-steps=1 must be an integer in \[5, 100000\]: the push is due in step 4"),
    "reproduce --out under a file": (lambda tmp: ["reproduce", "--steps", "1", "--push-steps", "5", "--out",
                                                  str(tmp / "f" / "r")], r"not a writable folder"),
    "reproduce missing gains": (lambda tmp: ["reproduce", "--gains", str(tmp / "none.json"), "--out",
                                             str(tmp / "r")], r"none\.json"),
    "unknown command": (lambda tmp: ["walk"], r"invalid choice: 'walk'"),
    # found by review
    "export negative seed": (lambda tmp: ["export", "--out", str(tmp / "e"), "--seed", "-5"],
                             r"--seed: -5 must be an integer in 0\.\."),
    "gains file not UTF-8": (lambda tmp: ["simulate", "--gains", _binary(tmp, "g.json", b'{"F0":1}\xff')],
                             r"cannot be read as JSON"),
    "config not UTF-8": (lambda tmp: ["simulate", "--config", _binary(tmp, "c.toml", b"steps = 3\n\xff")],
                         r"cannot read config"),
    "gait step time absurd": (lambda tmp: ["simulate", "--config", _toml(tmp, "[gait]\nstep_time = 1e-300\n")],
                              r"`step_time`=1e-300 s must be a finite number in \[0\.01, 100\]"),
    "gait foot speed absurd": (lambda tmp: ["simulate", "--config", _toml(tmp, "[gait]\nfoot_speed = 1e308\n")],
                               r"`foot_speed`=1e\+308 m/s must be"),
    "bench repeats unbounded": (lambda tmp: ["bench", "--out", str(tmp / "b.json"), "--repeats", "100000000"],
                                r"--repeats: 100000000 must be an integer in 1\.\.1000"),
    "reproduce push walk too long": (lambda tmp: ["reproduce", "--push-steps", "100000000", "--out", str(tmp / "r")],
                                     r"--push-steps=100000000 must be an integer in \[5, 100000\]"),
    # the issue "Reliability": an overflow, a huge integer, a key twice
    "gait step length overflows": (lambda tmp: ["simulate", "--config", _toml(tmp, "[gait]\nstep_length = 1e300\n")],
                                   r"\[gait\] of .*walk\.toml: `step_length`=1e\+300 m must be a finite number in "
                                   r"\(0, 100\] \(GAIT_LENGTH_MAX\)"),
    "gait hip height overflows": (lambda tmp: ["simulate", "--config", _toml(tmp, "[gait]\nhip_height_mid = 1e200\n")],
                                  r"`hip_height_mid`=1e\+200 m must be"),
    "gains 400-digit integer": (lambda tmp: ["simulate", "--gains", _gains_file(tmp, '{"F0": 1' + "0" * 400 + "}")],
                                r"gains\.json'?: `F0`=10000000000000000000\.\.\. \(401 characters\) N m must be a "
                                r"finite number"),
    "gains 400-digit integer in a list": (lambda tmp: ["simulate", "--gains",
                                                       _gains_file(tmp, '{"eta": [1, 1, 1, -1' + "0" * 400 + "]}")],
                                          r"gains\.json.*must be"),
    "gains key twice": (lambda tmp: ["simulate", "--gains", _gains_file(tmp, '{"F0": 100, "phi": 0.1, "F0": 200}')],
                        r"gains\.json' cannot be read as JSON \(the key 'F0' appears twice in one object\)"),
    "gains nested key twice": (lambda tmp: ["export", "--out", str(tmp / "e"), "--gains",
                                            _gains_file(tmp, '{"F0": 1, "x": {"a": 1, "a": 2}}')],
                               r"the key 'a' appears twice"),
    "config push step huge": (lambda tmp: ["simulate", "--config", _toml(tmp, "[push]\nstep = 1" + "0" * 400 + "\n")],
                              r"push\.step"),
}


def _binary(tmp_path, name: str, data: bytes) -> str:
    path = tmp_path / name
    path.write_bytes(data)
    return str(path)


@pytest.mark.parametrize("case", list(USER_ERRORS))
def test_user_error_is_one_line_exit_2(case, tmp_path):
    """Every user error: exit 2, stderr one line `workbench: error: ...`, no traceback, found before the work (all of
    these return in a few seconds, tune and bench before Ipopt or any timing), nothing written."""
    make_args, match = USER_ERRORS[case]
    (tmp_path / "f").write_text("a regular file")
    t0 = time.perf_counter()
    r = _run(*make_args(tmp_path))
    elapsed = time.perf_counter() - t0
    lines = r.stderr.splitlines()
    assert r.returncode == 2, f"{case}: exit {r.returncode}, stderr {r.stderr[-2000:]!r}"
    assert len(lines) == 1 and lines[0].startswith("workbench: error: "), f"{case}: stderr {r.stderr[-2000:]!r}"
    assert re.search(match, lines[0]), f"{case}: {lines[0]!r} does not say {match!r}"
    assert elapsed < 20, f"{case}: the error came after {elapsed:.1f} s of work"
    assert not (tmp_path / "r").exists() and not (tmp_path / "e").exists()
    assert not list(tmp_path.glob("**/*.npz")) and not list(tmp_path.glob("**/*.png"))


def test_debug_shows_the_traceback(tmp_path):
    r = _run("--debug", "simulate", "--gains", str(tmp_path / "none.json"))
    assert r.returncode == 2 and "Traceback (most recent call last)" in r.stderr, r.stderr
    assert r.stderr.splitlines()[-1].startswith("workbench: error: "), r.stderr
    r = _run("simulate", "--debug", "--gains", str(tmp_path / "none.json"))
    assert r.returncode == 2 and "Traceback" in r.stderr, r.stderr


def test_help_documents_the_exit_codes():
    r = _run("--help")
    text = " ".join(r.stdout.split())
    for code, words in ((cli.EXIT_OK, "done"), (cli.EXIT_USAGE, "usage or input error"),
                        (cli.EXIT_FAILED, "the run finished but its verdict is a failure"),
                        (cli.EXIT_INTERRUPTED, "interrupted")):
        assert f"{code} {words}" in text, f"exit {code} not documented in --help: {r.stdout}"
    assert (cli.EXIT_OK, cli.EXIT_USAGE, cli.EXIT_FAILED) == (0, 2, 3)


def test_interrupt_is_one_line_exit_130(monkeypatch, capsys):
    from workbench.cli import simulate

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(simulate, "_run_cli", interrupted)
    ignored = []  # in-process, the test run's own Ctrl-C must stay: the call is recorded, SIGINT left alone
    monkeypatch.setattr(importlib.import_module("workbench.cli.main"), "_ignore_further_interrupts",
                        lambda: ignored.append(True))
    assert main(["simulate"]) == cli.EXIT_INTERRUPTED
    assert ignored == [True]
    assert capsys.readouterr().err == "workbench: interrupted\n"


# ---------------------------------------------------------------- exit 3, --out folders
def test_walk_failure_exits_3_and_is_written(tmp_path):
    r = _run("simulate", "--steps", "6", "--push", "5000", "--out", str(tmp_path / "w"))
    assert r.returncode == cli.EXIT_FAILED, f"exit {r.returncode}: {r.stderr[-2000:]}"
    meta = json.loads((tmp_path / "w" / "walk.json").read_text())
    assert meta["status"] not in ("completed",) and meta["summary"]["status"] == meta["status"]
    assert WalkResult.load(tmp_path / "w" / "walk.npz").status == meta["status"]


def test_simulate_out_is_a_folder_never_a_stem(tmp_path):
    for name, steps in (("run.1", "2"), ("run.2", "3")):
        r = _run("simulate", "--steps", steps, "--out", str(tmp_path / name))
        assert r.returncode == 0, r.stderr[-2000:]
    assert WalkResult.load(tmp_path / "run.1" / "walk.npz").steps_completed == 2
    assert WalkResult.load(tmp_path / "run.2" / "walk.npz").steps_completed == 3
    existing = tmp_path / "existing_dir"
    existing.mkdir()
    (existing / "notes.txt").write_text("mine")
    assert _run("simulate", "--steps", "2", "--out", str(existing)).returncode == 0
    assert sorted(p.name for p in existing.iterdir()) == ["MANIFEST.json", "notes.txt", "walk.json", "walk.npz"]
    assert not (tmp_path / "existing_dir.npz").exists() and sorted(read_manifest(existing)) == ["walk.json",
                                                                                                  "walk.npz"]
    meta = json.loads((existing / "walk.json").read_text())
    assert meta["summary"]["steps_completed"] == 2 and meta["summary"]["status"] == "completed"
