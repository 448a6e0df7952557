"""Single-support dynamics (eq 1): D, C, G from the Lagrangian, energy, power, ground reaction, kinematics."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import random_state, vec
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import workbench as wb
from workbench.model.biped import COORDINATES

N_SPD = 1000


def _dyn_rhs(biped):
    """x = [q, dq] -> [dq, ddq] for zero torque and no couple, as one casadi Function."""
    x = ca.SX.sym("x", 10)
    ddq = biped.forward_dynamics(x[:5], x[5:], ca.DM.zeros(4), 0)
    return ca.Function("rhs", [x], [ca.vertcat(x[5:], ddq)]), x


def _total_energy(biped, q, dq):
    kin, pot = biped.energy(q, dq)
    return float(kin) + float(pot)


# ---------------------------------------------------------------------------------------------------------- D(q)


def test_mass_matrix_spd_seeded(biped, rng):
    qs = rng.uniform(-np.pi, np.pi, (N_SPD, 5))
    Ds = np.array(biped.mass_matrix.map(N_SPD)(qs.T)).reshape(5, N_SPD, 5).transpose(1, 0, 2)
    for k, (q, D) in enumerate(zip(qs, Ds)):
        asym = np.max(np.abs(D - D.T))
        assert asym <= 1e-12 * np.max(np.abs(D)), f"D not symmetric at sample {k}, q={q}: max |D-D^T|={asym:.3g}"
        lam = np.linalg.eigvalsh(D)
        assert lam[0] > 1e-6, f"D not positive definite at sample {k}, q={q}: eigenvalues {lam}"


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10.0, 10.0, allow_nan=False), min_size=5, max_size=5))
def test_mass_matrix_spd_hypothesis(q):
    D = np.array(_biped().mass_matrix(np.array(q)))
    assert np.allclose(D, D.T, rtol=0, atol=1e-12), f"D not symmetric at q={q}"
    lam = np.linalg.eigvalsh(D)
    assert lam[0] > 1e-6, f"D not positive definite at q={q}: eigenvalues {lam}"


_BIPED_CACHE: list = []


def _biped():
    # hypothesis does not mix with function-scoped fixtures; share one module-level model instead
    if not _BIPED_CACHE:
        _BIPED_CACHE.append(wb.Biped())
    return _BIPED_CACHE[0]


def test_mass_matrix_with_com_reading_is_spd(rng):
    b = wb.Biped(wb.BipedParams(inertia_about="com"))
    for k in range(50):
        q = rng.uniform(-np.pi, np.pi, 5)
        lam = np.linalg.eigvalsh(np.array(b.mass_matrix(q)))
        assert lam[0] > 0, f"inertia_about='com': D not PD at sample {k}, q={q}: {lam}"


def test_kinetic_energy_is_half_dq_D_dq(biped, rng):
    for k in range(20):
        q, dq = random_state(rng)
        kin = float(biped.energy(q=q, dq=dq)["kinetic"])
        quad = 0.5 * dq @ np.array(biped.mass_matrix(q)) @ dq
        assert kin == pytest.approx(quad, rel=1e-13), f"T != dq^T D dq / 2 at sample {k}"


# ------------------------------------------------------------------------------------------------------- C and G


def test_coriolis_quadratic_in_dq(biped, rng):
    for k in range(50):
        q, a = random_state(rng)
        b_ = 2 * rng.standard_normal(5)

        def C(v, q=q):
            return vec(biped.coriolis(q, v))

        scale = 1 + np.max(np.abs(C(a)))
        assert np.max(np.abs(C(np.zeros(5)))) == 0.0, f"C(q, 0) != 0 at sample {k}"
        err_h = np.max(np.abs(C(-2.5 * a) - 6.25 * C(a)))
        assert err_h <= 1e-12 * scale, f"C not homogeneous of degree 2 in dq at sample {k}: {err_h:.3g}"
        # parallelogram law characterises quadratic forms
        err_p = np.max(np.abs(C(a + b_) + C(a - b_) - 2 * C(a) - 2 * C(b_)))
        assert err_p <= 1e-11 * (scale + np.max(np.abs(C(b_)))), f"C fails the parallelogram law at sample {k}"


def _dD_dq_fd(biped, q, h=1e-5):
    """Partial derivatives dD/dq_i (5, 5, 5) by central differences (the test's oracle)."""
    out = np.empty((5, 5, 5))
    for i in range(5):
        e = np.zeros(5)
        e[i] = h
        out[i] = (np.array(biped.mass_matrix(q + e)) - np.array(biped.mass_matrix(q - e))) / (2 * h)
    return out


def test_coriolis_christoffel_and_skew_symmetry(biped, rng):
    """C = Cmat dq with Cmat from the Christoffel symbols of D (FD), and Ddot - 2 Cmat is skew symmetric."""
    worst = 0.0
    for k in range(20):
        q, dq = random_state(rng)
        dD = _dD_dq_fd(biped, q)  # dD[i][k, j] = d D_kj / d q_i
        # Cmat_kj = sum_i 1/2 (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) dq_i
        Cmat = 0.5 * (np.einsum("ikj,i->kj", dD, dq) + np.einsum("jki,i->kj", dD, dq)
                      - np.einsum("kij,i->kj", dD, dq))
        Ddot = np.einsum("ikj,i->kj", dD, dq)
        C = vec(biped.coriolis(q, dq))
        err = np.max(np.abs(Cmat @ dq - C))
        worst = max(worst, err)
        assert err <= 1e-6 * (1 + np.max(np.abs(C))), f"C != Cmat dq (Christoffel, FD) at sample {k}: {err:.3g}"
        N = Ddot - 2 * Cmat
        assert np.max(np.abs(N + N.T)) <= 1e-6, f"Ddot - 2 Cmat not skew symmetric at sample {k}"
        # the passivity identity holds for the vector C itself, exactly up to the FD error in Ddot
        assert abs(dq @ (Ddot @ dq - 2 * C)) <= 1e-6 * (1 + abs(dq @ C)), f"dq^T (Ddot dq - 2C) != 0 at {k}"
    print(f"\nChristoffel FD check: max |Cmat dq - C| = {worst:.2e}")


def test_gravity_is_gradient_of_potential(biped, rng):
    h = 1e-6
    for k in range(20):
        q, _ = random_state(rng)
        G = vec(biped.gravity(q))
        fd = np.array([(float(biped.energy(q=q + h * e, dq=np.zeros(5))["potential"])
                    - float(biped.energy(q=q - h * e, dq=np.zeros(5))["potential"]))
                       / (2 * h) for e in np.eye(5)])
        assert np.max(np.abs(G - fd)) <= 1e-6, f"G != dV/dq (FD) at sample {k}: {G} vs {fd}"
        com = vec(biped.kinematics(q=q)["com"])
        V = float(biped.energy(q=q, dq=np.zeros(5))["potential"])
        assert V == pytest.approx(biped.params.total_mass * 9.81 * com[1], rel=1e-12), "V != m g y_com"


# ---------------------------------------------------------------------------------------------- energy and power


ENERGY_STATES = [
    (np.array([0.6, -0.09, 0.68, 0.6, 0.087]), np.zeros(5)),                # reference pose at rest
    (np.array([0.2, 0.1, 0.3, 0.5, 0.1]), np.array([1.0, -1.0, 0.5, 2.0, 0.3])),
    (np.array([-0.3, 0.4, -0.2, 0.1, -0.2]), np.array([-2.0, 1.5, 1.0, -1.0, 1.0])),
    (np.array([1.0, -0.5, 0.8, 1.2, 0.3]), np.array([0.5, 0.5, -3.0, 2.0, -1.0])),
]


@pytest.mark.parametrize("k", range(len(ENERGY_STATES)))
def test_unforced_motion_conserves_energy(biped, k):
    q0, dq0 = ENERGY_STATES[k]
    rhs, _ = _dyn_rhs(biped)
    sol = solve_ivp(lambda t, x: vec(rhs(x)), (0.0, 1.0), np.r_[q0, dq0], method="DOP853", rtol=1e-11,
                    atol=1e-11, dense_output=False)
    assert sol.success, f"state {k}: {sol.message}"
    E = np.array([_total_energy(biped, x[:5], x[5:]) for x in sol.y.T])
    kin = np.array([float(biped.energy(q=x[:5], dq=x[5:])["kinetic"]) for x in sol.y.T])
    scale = max(abs(E[0]), kin.max())
    drift = np.max(np.abs(E - E[0])) / scale
    print(f"\nenergy drift, state {k}: max |E(t) - E(0)| / {scale:.1f} J = {drift:.2e} over 1 s ({sol.nfev} evals,"
          f" max |dq| = {np.abs(sol.y[5:]).max():.1f} rad/s)")
    assert drift < 1e-8, f"state {k}: energy drifts by {drift:.3g} (relative) with zero torque"


def test_casadi_integrator_matches_scipy(biped):
    """Two independent integrators on the same right-hand side agree (CVODES vs DOP853)."""
    rhs, x = _dyn_rhs(biped)
    tf = 0.3
    F = ca.integrator("F", "cvodes", {"x": x, "ode": rhs(x)}, 0.0, tf, {"abstol": 1e-12, "reltol": 1e-12})
    for k, (q0, dq0) in enumerate(ENERGY_STATES):
        x0 = np.r_[q0, dq0]
        xc = vec(F(x0=x0)["xf"])
        xs = solve_ivp(lambda t, y: vec(rhs(y)), (0.0, tf), x0, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        err = np.max(np.abs(xc - xs))
        print(f"\nCVODES vs DOP853, state {k}: max |x_cvodes - x_dop853| at t={tf} s = {err:.2e}")
        assert err < 1e-7, f"state {k}: CVODES and DOP853 disagree by {err:.3g} at t = {tf} s"


def test_power_balance_ad(biped, rng):
    """dE/dt = dq^T U along the flow with random torques and torso couple (AD of E, forward_dynamics)."""
    q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    tau, M = ca.SX.sym("tau", 4), ca.SX.sym("M")
    kin, pot = biped.energy(q, dq)
    E = kin + pot
    ddq = biped.forward_dynamics(q, dq, tau, M)
    dEdt = ca.jtimes(E, q, dq) + ca.jtimes(E, dq, ddq)
    f = ca.Function("power", [q, dq, tau, M], [dEdt, ca.dot(dq, ca.vertcat(tau, M))])
    for k in range(200):
        qk, dqk = random_state(rng)
        tk, mk = 100 * rng.standard_normal(4), 300 * rng.standard_normal()
        lhs, rhs = (float(v) for v in f(qk, dqk, tk, mk))
        assert lhs == pytest.approx(rhs, rel=1e-9, abs=1e-8), f"dE/dt != dq^T U at sample {k}: {lhs} vs {rhs}"


def test_power_balance_finite_difference(biped, rng):
    """The same identity with finite differences of E along a short integrated trajectory (the oracle)."""
    x = ca.SX.sym("x", 10)
    u = ca.SX.sym("u", 5)
    rhs = ca.Function("rhs_u", [x, u], [ca.vertcat(x[5:], biped.forward_dynamics(x[:5], x[5:], u[:4], u[4]))])
    h = 1e-4
    for k in range(5):
        q, dq = random_state(rng)
        U = np.r_[50 * rng.standard_normal(4), 200 * rng.standard_normal()]
        sol = solve_ivp(lambda t, y, U=U: vec(rhs(y, U)), (-h, h), np.r_[q, dq], method="DOP853", rtol=1e-13,
                        atol=1e-13, t_eval=[-h, 0.0, h])
        xs = sol.y.T  # the flow through the random state (at t = -h), sampled at -h, 0, +h
        Es = [_total_energy(biped, y[:5], y[5:]) for y in xs]
        dEdt = (Es[2] - Es[0]) / (2 * h)
        P = xs[1][5:] @ U
        assert dEdt == pytest.approx(P, rel=1e-5, abs=1e-4), f"sample {k}: FD dE/dt={dEdt} vs dq^T U={P}"


def test_angular_momentum_balance(biped, rng):
    """About the stance foot: dH/dt = -m g x_com - M (joint torques are internal; +M pitches forward, clockwise)."""
    q, dq = ca.SX.sym("q", 5), ca.SX.sym("dq", 5)
    tau, M = ca.SX.sym("tau", 4), ca.SX.sym("M")
    H = biped.angular_momentum(q, dq, ca.DM.zeros(2))
    ddq = biped.forward_dynamics(q, dq, tau, M)
    dHdt = ca.Function("dH", [q, dq, tau, M], [ca.jtimes(H, q, dq) + ca.jtimes(H, dq, ddq)])
    mg = biped.params.total_mass * biped.params.gravity
    for k in range(100):
        qk, dqk = random_state(rng)
        tk, mk = 100 * rng.standard_normal(4), 300 * rng.standard_normal()
        x_com = vec(biped.kinematics(q=qk)["com"])[0]
        lhs = float(dHdt(qk, dqk, tk, mk))
        assert lhs == pytest.approx(-mg * x_com - mk, rel=1e-9, abs=1e-8), (
            f"sample {k}: dH/dt={lhs} but external moment -m g x_com - M = {-mg * x_com - mk}")


# --------------------------------------------------------------------------------------------- ground reaction


def test_ground_reaction_equals_floating_constraint_force(biped, rng):
    """grf = the stance-foot constraint force of the 7-DOF model with the stance foot held."""
    qc, dqc = ca.SX.sym("qc", 7), ca.SX.sym("dqc", 7)
    Js_sym = biped.stance_foot_jacobian(qc)
    dJs_dq = ca.Function("dJs_dq", [qc, dqc], [ca.jtimes(ca.mtimes(Js_sym, dqc), qc, dqc)])
    worst = 0.0
    for k in range(100):
        q, dq = random_state(rng)
        tau, M = 100 * rng.standard_normal(4), 100 * rng.standard_normal()
        xc, dxc = np.r_[q, 0.0, 0.0], np.r_[dq, 0.0, 0.0]
        Dc = np.array(biped.floating_mass_matrix(xc))
        fc = vec(biped.floating_bias(xc, dxc))
        Js = np.array(biped.stance_foot_jacobian(xc))
        Uc = np.r_[tau, M, 0.0, 0.0]
        # Dc ddqc + fc = Uc + Js^T F,  Js ddqc + dJs dqc = 0
        A = np.block([[Dc, -Js.T], [Js, np.zeros((2, 2))]])
        sol = np.linalg.solve(A, np.r_[Uc - fc, -vec(dJs_dq(xc, dxc))])
        ddq7, F = sol[:7], sol[7:]
        ddq = vec(biped.forward_dynamics(q, dq, tau, M))
        grf = vec(biped.ground_reaction(q, dq, ddq))
        assert np.max(np.abs(ddq7[5:])) < 1e-9, f"sample {k}: held stance foot accelerates: {ddq7[5:]}"
        assert np.allclose(ddq7[:5], ddq, rtol=1e-9, atol=1e-8), f"sample {k}: 7-DOF ddq != forward_dynamics"
        err = np.max(np.abs(grf - F))
        worst = max(worst, err / (1 + np.max(np.abs(F))))
        assert err <= 1e-8 * (1 + np.max(np.abs(F))), f"sample {k}: grf={grf} vs constraint force {F}"
    print(f"\nground reaction vs 7-DOF constraint force: max relative error {worst:.2e}")


def test_ground_reaction_at_rest_is_weight(biped, rng):
    q, _ = random_state(rng)
    grf = vec(biped.ground_reaction(q, np.zeros(5), np.zeros(5)))
    assert np.allclose(grf, [0.0, biped.params.total_mass * 9.81], atol=1e-10), f"static grf {grf} != (0, m g)"


# ------------------------------------------------------------------------------------------------- kinematics


def test_kinematics_link_lengths_and_conventions(biped, rng):
    p = biped.params
    for k in range(50):
        q, _ = random_state(rng, q_scale=np.pi)
        knee, hip, sknee, sfoot, top, coms, _ = (np.array(v) for v in biped.kinematics(q))
        knee, hip, sknee, sfoot, top = (v.ravel() for v in (knee, hip, sknee, sfoot, top))
        for name, a, b, length in (("stance tibia", np.zeros(2), knee, p.len_tibia),
                                   ("stance femur", knee, hip, p.len_femur), ("swing femur", hip, sknee, p.len_femur),
                                   ("swing tibia", sknee, sfoot, p.len_tibia), ("torso", hip, top, p.len_torso)):
            assert np.linalg.norm(b - a) == pytest.approx(length, abs=1e-14), f"{name} length wrong at sample {k}"
        # COM distances from the proximal joint (spec: proximal reading)
        for name, j, c, d in (("torso", hip, coms[:, 0], p.com_torso), ("stance femur", hip, coms[:, 1], p.com_femur),
                              ("stance tibia", knee, coms[:, 2], p.com_tibia),
                              ("swing femur", hip, coms[:, 3], p.com_femur),
                              ("swing tibia", sknee, coms[:, 4], p.com_tibia)):
            assert np.linalg.norm(c - j) == pytest.approx(d, abs=1e-14), f"{name} COM distance wrong at sample {k}"
    # torso angle: positive q0 leans the torso forward
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.1])
    _, hip, _, _, top, _, _ = (vec(v) for v in biped.kinematics(q))
    assert top[0] > hip[0], "q0 > 0 must lean the torso forward (+x)"
    # straight legs, upright torso: hip at leg length above the foot, swing foot on the ground under the hip
    _, hip, _, sfoot, _, _, _ = (vec(v) for v in biped.kinematics(np.zeros(5)))
    assert np.allclose(hip, [0, 0.81]) and np.allclose(sfoot, [0, 0]), "zero pose is not straight-legged"


def test_hip_and_swing_foot_velocities_are_jacobian_products(biped, rng):
    h = 1e-6
    for k in range(20):
        q, dq = random_state(rng)
        for name, fun in (("hip", biped.hip), ("swing_foot", biped.swing_foot)):
            v = vec(fun(q=q, dq=dq)["v"])
            fd = (vec(fun(q=q + h * dq, dq=dq)["p"]) - vec(fun(q=q - h * dq, dq=dq)["p"])) / (2 * h)
            assert np.allclose(v, fd, atol=1e-7), f"{name} velocity != FD of position at sample {k}"


def test_coordinate_names():
    assert COORDINATES == ("q1", "q2", "q3", "q4", "q0")


def test_joint_couples_map_to_generalised_forces(biped):
    """Virtual work of the spec's physical couples (counter-clockwise +) gives U = [tau1..tau4, M] exactly."""
    from workbench.model.biped import LINKS, symbolic_kinematics

    q = ca.SX.sym("q", 5)
    ang = dict(zip(LINKS, symbolic_kinematics(biped.params, q).angles_ccw))
    grad = {k: ca.Function(k, [q], [ca.gradient(a, q)])(np.zeros(5)) for k, a in ang.items()}
    grad = {k: vec(v) for k, v in grad.items()}
    pairs = {  # coordinate: (link receiving +tau, link receiving -tau)
        0: ("stance_femur", "stance_tibia"), 1: ("torso", "stance_femur"),
        2: ("swing_femur", "torso"), 3: ("swing_femur", "swing_tibia"),
    }
    for i, (plus, minus) in pairs.items():
        U = grad[plus] - grad[minus]
        assert np.array_equal(U, np.eye(5)[i]), f"tau{i + 1} (+ on {plus}, - on {minus}) gives U={U}"
    # a couple pitching the torso forward is clockwise: -1 times the torso's counter-clockwise angle
    assert np.array_equal(-grad["torso"], np.eye(5)[4]), f"torso couple gives U={-grad['torso']}"
