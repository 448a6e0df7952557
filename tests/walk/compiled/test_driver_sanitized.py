"""The C driver under AddressSanitizer and UndefinedBehaviorSanitizer: the generated model and the driver compiled
with the sanitizers into a small program (sanitized_run.c) that walks with exactly sized heap buffers; a nominal
walk (its trace truncated), a fall, a lift-off and a sensitivity walk whose mesh record is too short must run
clean and give the regular library's outputs byte for byte (the samples' on-demand outputs included). The regular
library compared is built without FMA contraction (``-ffp-contract=fast`` off, like the sanitized build): with it,
the rounding depends on which products the optimiser fuses. Slow: the sanitized build of the model takes minutes."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from workbench.core import layout as L
from workbench.model.control import SurfaceGains
from workbench.walk.compiled import abi
from workbench.walk.compiled.fastwalk import FastWalk
from workbench.walk.compiled.fastwalk_model import FLAGS
from workbench.walk.options import DriverOptions, PushParams, SimOptions, as_disturbance, disturbance_table
from workbench.walk.walker import Walker

pytestmark = [pytest.mark.slow, pytest.mark.codegen]

SANITIZE = ("-std=c99", "-g", "-O1", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
            "-fno-sanitize-recover=undefined")
CASES = {
    "nominal": (SurfaceGains.paper(), 10, None, DriverOptions(trace=200), SimOptions(), 0),
    "fall": (SurfaceGains.paper(), 20, PushParams(torque=5000.0, duration=0.05, step=3, start=0.1), DriverOptions(),
             SimOptions(pinned=True), 0),
    "lift_off": (SurfaceGains.paper(F0=1500), 10, PushParams.paper(), DriverOptions(), SimOptions(), 0),
    "sens": (SurfaceGains.paper(), 2, None, DriverOptions(), SimOptions(), 50),
}


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory):
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("needs a C compiler")
    tmp = tmp_path_factory.mktemp("sanitized")
    probe = tmp / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    if subprocess.run([cc, *SANITIZE, str(probe), "-o", str(tmp / "probe")], capture_output=True).returncode:
        pytest.skip("the compiler cannot build with -fsanitize=address,undefined here")
    fast = Walker()._fast_walk()
    src = Path(fast.library.directory)
    exe = tmp / "sanitized_run"
    cmd = [cc, *SANITIZE, "-I", str(src), str(src / "fastwalk_model.c"), str(src / "fastwalk_driver.c"),
           str(Path(__file__).with_name("sanitized_run.c")), "-lm", "-o", str(exe)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    # the regular library of the same sources without FMA contraction, as the sanitized build (cached)
    plain = FastWalk(fast.plant, fast.controller, flags=tuple(f for f in FLAGS if f != "-ffp-contract=fast"))
    return fast, plain._driver, exe, tmp


@pytest.mark.parametrize("case", list(CASES))
def test_driver_runs_clean_under_the_sanitizers(sanitized, case):
    fast, driver_plain, exe, tmp = sanitized
    gains, steps, push, driver, options, cap_mesh = CASES[case]
    sens = case == "sens"
    plan = fast._plan(options, driver)
    cap, n_table = plan.capacity(steps), plan.n_table
    x0, g, theta = fast.x_reference.copy(), gains.as_vector(), fast.theta
    p = np.ascontiguousarray(disturbance_table(as_disturbance(push), steps))
    sens_opt = np.array([0.1, 0.02, L.SENS_COLUMNS.size])
    head = np.array([steps, cap, n_table, driver.trace, float(sens), cap_mesh], dtype=float)
    np.concatenate([head, x0, g, p.ravel(), theta, plan.opt, sens_opt]).tofile(tmp / f"{case}.in")
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1", UBSAN_OPTIONS="print_stacktrace=1")
    run = subprocess.run([str(exe), str(tmp / f"{case}.in"), str(tmp / f"{case}.out")], capture_output=True,
                         text=True, env=env, timeout=600)
    assert run.returncode == 0 and "Sanitizer" not in run.stderr and "runtime error" not in run.stderr, run.stderr
    buf = abi.CallBuffers(steps, cap, n_table, driver.trace, sens_opt=sens_opt if sens else None, cap_mesh=cap_mesh)
    code = (driver_plain.run_sens if sens else driver_plain.run)(buf.inputs(x0, g, p, theta, plan.opt).ref)
    m, n = int(L.COUNTS.part(buf.counts, "steps")), int(L.COUNTS.part(buf.counts, "samples"))
    if not sens and n:
        assert driver_plain.outputs(buf.ref) == n
    parts = [buf.info, buf.x_end, buf.steps[:m].ravel(), buf.samples[:n].ravel()]
    expected = np.concatenate(parts + ([buf.sens[:m].ravel()] if sens else []))
    assert f"status {code} " in run.stdout, run.stdout
    assert (tmp / f"{case}.out").read_bytes() == expected.tobytes(), "the sanitized build walked differently"
    if sens:
        assert int(buf.n_mesh[0]) > cap_mesh, "the short mesh record was not exercised"
