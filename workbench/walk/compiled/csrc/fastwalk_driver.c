/* The hybrid walk of the five-link biped stepped in compiled code (driver of workbench/walk/compiled/fastwalk.py).
 *
 * Compiled together with the CasADi-generated "fastwalk_model.c" (header "fastwalk_model.h"), which provides
 *   fastwalk_ref(t)                       -> r = [q_d, dq_d, ddq_d] (15)
 *   fastwalk_refd(t)                      -> r, rdot = dr/dt (15)
 * (theta = [plant, model] parameters, THETA; each closed-loop function also comes as fastwalk_<name>_p, for a plant
 * that differs from the model: the driver calls the plain one when the two halves of theta are equal)
 *   fastwalk_rhs(x, r, gains, couple, theta) -> xdot (10)
 *   fastwalk_jac(x, r, rdot, gains, couple, theta) -> xdot (10), [d ddq/dq, d ddq/ddq] (5x10, column-major), d ddq/dt (5),
 *                                            ev (5), |s| - phi (4), its rate along xdot (4)
 *   fastwalk_evt(x, r, gains, couple, theta) -> ev = [height, ahead, hip_y, grf_y, foot_vy]
 *   fastwalk_out(x, r, gains, couple, theta) -> tau (4), s (4), grf (2)
 *   fastwalk_impact(x, theta)             -> x_plus (10), impulse (2)
 *   fastwalk_var(x, r, gains, couple, theta) -> d ddq/dx (5x10), d ddq/d gains (5xNG), d ddq/d couple (5)
 *   fastwalk_varx(x, r, gains, couple, theta) -> d ddq/dx (5x10)
 *   fastwalk_touchdown(x, theta)          -> d height/dx, d ahead/dx (10 each), d x_plus/dx (10x10)
 * (var, varx and touchdown: for fastwalk_run_sens)
 * (every output dense). One fastwalk_jac call per accepted step gives everything at its base point; it is made at
 * the end point of the previous step, whose event values it also gives.
 *
 * Integrator: Rodas5P (Steinebach 2023: 8 stages, order 5 with an embedded order 4, stiffly accurate, L-stable,
 * and unlike RODAS4 free of most of the order reduction on Prothero-Robinson-type problems, which is what the
 * boundary layer's fast, time-varying manifold s = 0 is) with the exact Jacobian, an RMS error norm with
 * atol + rtol max(|x|, |x_new|), a predictive (Gustafsson) step-size controller and the method's order-4 dense
 * output. The top half of the
 * Jacobian is [0 I] (xdot = [dq, ddq]), so (I/(gamma h) - J) is solved through a 5x5 Schur complement.
 * Events (touchdown, scuff, fall, lift-off) are located on the step's dense output, then refined by re-integrating
 * the accepted step with a shorter step (the same Jacobian; chord-Newton inside a bracket), so the located state is
 * as accurate as an accepted step. Each step's couple acts only within its own step (t_step in [start, start +
 * duration) of its row of the disturbance table), and the ground's levels (the row's rise ahead of the stance foot,
 * the previous row's below it behind) are subtracted from the swing foot's height in every event evaluation.
 *
 * No allocation: every work array lives on the stack or is passed in (the reference table of the sample grids);
 * the function is re-entrant (thread-safe). The walk records the state (and the couple) at the samples only; the
 * outputs there (tau, s, grf) are computed on demand by fastwalk_outputs, on the same call's buffers.
 * The entry points fastwalk_run and fastwalk_run_sens take one struct, fastwalk_call, of every input, buffer and
 * capacity. It, the entry points' prototypes and the layouts of every array passed in or out are generated into
 * fastwalk_layout.h from workbench/core/layout.py (Python's ctypes twin: workbench/walk/compiled/abi.py).
 * The walk itself is run_walk and the pieces after it (walk_begin, stride_begin, advance: plan_step, attempt,
 * end_point, crossing, plain_step or event_step, touchdown; walk_finish), over three records: Walk, Stride and
 * Attempt.
 */
#define _POSIX_C_SOURCE 199309L /* clock_gettime, for fastwalk_time_parts */
#if defined(__APPLE__)
#define _DARWIN_C_SOURCE /* which _POSIX_C_SOURCE alone would hide */
#endif
#include <float.h>
#include <limits.h>
#include <math.h>
#include <string.h>
#include <time.h>

#include "fastwalk_model.h"

/* ABI_VERSION, NX, NQ, NR, NEV, NG, the buffers' column offsets (SMP_*, STP_*, SCF_*, INF_*, STA_*, TRC_*), the
 * option indices O_*, the status, detail and sample-kind codes S_*, D_*, K_*, GROUND_TOL, the call struct
 * fastwalk_call and the entry points' prototypes: generated from workbench/core/layout.py, the one place they are
 * written */
#include "fastwalk_layout.h"

/* event kinds */
/* E_TRIP: g = -ahead, the swing foot passing the stance foot; it is a trip when the foot is below the ground
 * there. Armed only while the foot is below the ground (a scuff in progress, or begun in the same step), so a
 * normal swing above the ground costs nothing; the passing is a slow, monotone crossing, so unlike the brief
 * excursion below the ground ahead it cannot hide inside one integration step. */
enum { E_HEIGHT, E_HIP, E_TORSO_FWD, E_TORSO_BACK, E_GRF, E_TRIP, N_EVT };

#define MAXI(a, b) ((a) > (b) ? (a) : (b))
#define W_SZ0 MAXI(MAXI(fastwalk_rhs0_SZ_W, fastwalk_jac0_SZ_W), MAXI(fastwalk_evt0_SZ_W, fastwalk_out0_SZ_W))
#define IW_SZ0 MAXI(MAXI(fastwalk_rhs0_SZ_IW, fastwalk_jac0_SZ_IW), MAXI(fastwalk_evt0_SZ_IW, fastwalk_out0_SZ_IW))
#define W_SZ1 MAXI(MAXI(MAXI(fastwalk_rhs_SZ_W, fastwalk_jac_SZ_W), MAXI(fastwalk_evt_SZ_W, fastwalk_out_SZ_W)), \
                  MAXI(MAXI(fastwalk_impact_SZ_W, fastwalk_ref_SZ_W), MAXI(fastwalk_refd_SZ_W, 1)))
#define IW_SZ1 MAXI(MAXI(MAXI(fastwalk_rhs_SZ_IW, fastwalk_jac_SZ_IW), MAXI(fastwalk_evt_SZ_IW, fastwalk_out_SZ_IW)), \
                   MAXI(MAXI(fastwalk_impact_SZ_IW, fastwalk_ref_SZ_IW), MAXI(fastwalk_refd_SZ_IW, 1)))
#define W_SZ2 MAXI(MAXI(fastwalk_var_SZ_W, fastwalk_varx_SZ_W), fastwalk_touchdown_SZ_W)
#define IW_SZ2 MAXI(MAXI(fastwalk_var_SZ_IW, fastwalk_varx_SZ_IW), fastwalk_touchdown_SZ_IW)
#define W_SZP MAXI(MAXI(MAXI(fastwalk_rhs0_p_SZ_W, fastwalk_jac0_p_SZ_W), MAXI(fastwalk_evt0_p_SZ_W, fastwalk_out0_p_SZ_W)), \
                  MAXI(MAXI(MAXI(fastwalk_rhs_p_SZ_W, fastwalk_jac_p_SZ_W), MAXI(fastwalk_evt_p_SZ_W, fastwalk_out_p_SZ_W)), \
                       MAXI(fastwalk_var_p_SZ_W, fastwalk_varx_p_SZ_W)))
#define IW_SZP MAXI(MAXI(MAXI(fastwalk_rhs0_p_SZ_IW, fastwalk_jac0_p_SZ_IW), MAXI(fastwalk_evt0_p_SZ_IW, fastwalk_out0_p_SZ_IW)), \
                   MAXI(MAXI(MAXI(fastwalk_rhs_p_SZ_IW, fastwalk_jac_p_SZ_IW), MAXI(fastwalk_evt_p_SZ_IW, fastwalk_out_p_SZ_IW)), \
                        MAXI(fastwalk_var_p_SZ_IW, fastwalk_varx_p_SZ_IW)))
#define W_SZ MAXI(MAXI(MAXI(W_SZ0, W_SZ1), W_SZ2), W_SZP)
#define IW_SZ MAXI(MAXI(MAXI(IW_SZ0, IW_SZ1), IW_SZ2), IW_SZP)
#define ARG_SZ MAXI(MAXI(MAXI(fastwalk_rhs_SZ_ARG, fastwalk_jac_SZ_ARG), MAXI(fastwalk_evt_SZ_ARG, fastwalk_out_SZ_ARG)), \
                    MAXI(MAXI(fastwalk_rhs0_SZ_ARG, fastwalk_jac0_SZ_ARG), MAXI(fastwalk_evt0_SZ_ARG, fastwalk_out0_SZ_ARG)))
#define ARG_SZP MAXI(MAXI(MAXI(fastwalk_rhs_p_SZ_ARG, fastwalk_jac_p_SZ_ARG), MAXI(fastwalk_evt_p_SZ_ARG, fastwalk_out_p_SZ_ARG)), \
                     MAXI(MAXI(fastwalk_rhs0_p_SZ_ARG, fastwalk_jac0_p_SZ_ARG), MAXI(fastwalk_evt0_p_SZ_ARG, fastwalk_out0_p_SZ_ARG)))
#define RES_SZ MAXI(MAXI(MAXI(fastwalk_rhs_SZ_RES, fastwalk_jac_SZ_RES), MAXI(fastwalk_evt_SZ_RES, fastwalk_out_SZ_RES)), \
                    MAXI(MAXI(fastwalk_rhs0_SZ_RES, fastwalk_jac0_SZ_RES), MAXI(fastwalk_evt0_SZ_RES, fastwalk_out0_SZ_RES)))
#define RES_SZP MAXI(MAXI(MAXI(fastwalk_rhs_p_SZ_RES, fastwalk_jac_p_SZ_RES), MAXI(fastwalk_evt_p_SZ_RES, fastwalk_out_p_SZ_RES)), \
                     MAXI(MAXI(fastwalk_rhs0_p_SZ_RES, fastwalk_jac0_p_SZ_RES), MAXI(fastwalk_evt0_p_SZ_RES, fastwalk_out0_p_SZ_RES)))
#define NARG MAXI(MAXI(ARG_SZ, ARG_SZP), 6)
#define NRES MAXI(MAXI(RES_SZ, RES_SZP), 6)

/* Rodas5P coefficients (Steinebach 2023, "Construction of Rosenbrock-Wanner method Rodas5P and numerical
 * benchmarks within the Julia Differential Equations package", BIT 63:27), in the W-transformed form of Hairer &
 * Wanner: (I / (gamma h) - J) k_i = f(t + c_i h, x + sum_j A_ij k_j) + d_i h f_t + sum_j C_ij k_j / h; stages 6-8 add
 * the previous increment to the argument (stiffly accurate); x_new = argument of stage 8 + k_8, error estimate k_8;
 * dense output x(theta) = x0 (1 - theta) + theta (x_new + (1 - theta) (H1 k + theta (H2 k + theta H3 k))). */
#define NS 8
static const double GAM = 0.21193756319429014;
static const double RA[6][5] = {
    {0, 0, 0, 0, 0},
    {3.0, 0, 0, 0, 0},
    {2.849394379747939, 0.45842242204463923, 0, 0, 0},
    {-6.954028509809101, 2.489845061869568, -10.358996098473584, 0, 0},
    {2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641, 0},
    {-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256, 0.030198172008377946}};
static const double RC[NS][7] = {
    {0, 0, 0, 0, 0, 0, 0},
    {-14.155112264123755, 0, 0, 0, 0, 0, 0},
    {-17.97296035885952, -2.859693295451294, 0, 0, 0, 0, 0},
    {147.12150275711716, -1.41221402718213, 71.68940251302358, 0, 0, 0, 0},
    {165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306, 0, 0, 0},
    {24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125, -0.6610691825249471, 0, 0},
    {30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783, -19.097331116725623,
     -28.087943162872662, 0},
    {37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047, -40.06618937091002,
     -54.66780262877968, -9.48861652309627}};
static const double RCT[NS] = {0, 0.6358126895828704, 0.4095798393397535, 0.9769306725060716, 0.4288403609558664,
                               1, 1, 1};
static const double RD[NS] = {0.21193756319429014, -0.42387512638858027, -0.3384627126235924, 1.8046452872882734,
                              2.325825639765069, 0, 0, 0};
static const double RH[3][NS] = {
    {25.948786856663858, -2.5579724845846235, 10.433815404888879, -2.3679251022685204, 0.524948541321073,
     1.1241088310450404, 0.4272876194431874, -0.17202221070155493},
    {-9.91568850695171, -0.9689944594115154, 3.0438037242978453, -24.495224566215796, 20.176138334709044,
     15.98066361424651, -6.789040303419874, -6.710236069923372},
    {11.419903575922262, 2.8879645146136994, 72.92137995996029, 80.12511834622643, -52.072871366152654,
     -59.78993625266729, -0.15582684282751913, 4.883087185713722}};
/* exponent of the step-size controller: the embedded solution has order 4, its error O(h^5) */
#define ERR_EXP 0.2


/* after entering a boundary layer, the next step starts at KINK_H times the transient's time constant
 * phi / |ds/dt| (the layer's fast rate k/phi) */
#ifndef KINK_H
#define KINK_H 0.5
#endif

typedef struct {
    const double *gains;
    const double *opt;
    const double *theta; /* THETA: the plant's and the model's parameters */
    int same;            /* the two halves of theta are equal: the plant is the model (the plain functions) */
    double level_ahead, level_behind; /* the ground's height ahead of and behind the stance foot (this step) */
    long stats[STA_W];
    int trip_armed; /* the swing foot is (or has gone) below the ground in the current integration step */
    struct Sens_ *sn; /* the variational equations (fastwalk_run_sens), or NULL */
} Ctx;

/* everything at the start of an integration step, from one call of fastwalk_jac */
typedef struct {
    double t, te, couple; /* te: evaluation time (the right limit after a jump breakpoint) */
    double x[NX], r[NR], rd[NR], f[NX], jab[NQ * 2 * NQ], ft[NQ], ev[NEV], sg[4], dsg[4];
} Base;

typedef struct {
    double xnew[NX], d[3][NX];
    double err;
    double t_end, r[NR], rd[NR]; /* the reference and its rate at t_end = base t + h (the stages at c = 1) */
} Trial;

/* the model's functions of (x, r, gains, couple) */
static int callx(Ctx *c, int which, const double *x, const double *r, double couple, double **res) {
    const double *arg[NARG];
    double *rr[NRES];
    casadi_int iw[IW_SZ];
    double w[W_SZ];
    int i;
    arg[0] = x;
    arg[1] = r;
    arg[2] = c->gains;
    arg[3] = &couple;
    arg[4] = c->theta;
    for (i = 0; i < 6; ++i) rr[i] = res[i];
    /* couple == 0 (nearly always): the couple-free variants, which skip the couple's D^-1 e5; the plant equal to
     * the model: the variants without the plant's own 5x5 solve */
    if (c->same) {
        switch (which) {
        case 0: c->stats[STA_RHS]++; return couple == 0.0 ? fastwalk_rhs0(arg, rr, iw, w, 0) : fastwalk_rhs(arg, rr, iw, w, 0);
        case 2: c->stats[STA_EVENTS]++; return couple == 0.0 ? fastwalk_evt0(arg, rr, iw, w, 0) : fastwalk_evt(arg, rr, iw, w, 0);
        default: c->stats[STA_OUTPUTS]++; return couple == 0.0 ? fastwalk_out0(arg, rr, iw, w, 0) : fastwalk_out(arg, rr, iw, w, 0);
        }
    }
    switch (which) {
    case 0: c->stats[STA_RHS]++; return couple == 0.0 ? fastwalk_rhs0_p(arg, rr, iw, w, 0) : fastwalk_rhs_p(arg, rr, iw, w, 0);
    case 2: c->stats[STA_EVENTS]++; return couple == 0.0 ? fastwalk_evt0_p(arg, rr, iw, w, 0) : fastwalk_evt_p(arg, rr, iw, w, 0);
    default: c->stats[STA_OUTPUTS]++; return couple == 0.0 ? fastwalk_out0_p(arg, rr, iw, w, 0) : fastwalk_out_p(arg, rr, iw, w, 0);
    }
}

/* The swing foot's height above the ground under it: the level ahead of the stance foot (the foothold the step
 * lands on) or behind it (the foothold it left); on flat ground both are 0 and ev is unchanged. */
static void ground_events(const Ctx *c, double *ev) {
    ev[EV_HEIGHT] -= ev[EV_AHEAD] > 0 ? c->level_ahead : c->level_behind;
}

/* the reference r(t) (and its rate rd(t) if rd); counted in c's stats (c may be NULL) */
static void reference(Ctx *c, double t, double *r, double *rd) {
    const double *arg[MAXI(fastwalk_refd_SZ_ARG, fastwalk_ref_SZ_ARG) > 1 ? MAXI(fastwalk_refd_SZ_ARG,
                                                                                 fastwalk_ref_SZ_ARG) : 1];
    double *res[MAXI(fastwalk_refd_SZ_RES, fastwalk_ref_SZ_RES) > 2 ? MAXI(fastwalk_refd_SZ_RES,
                                                                           fastwalk_ref_SZ_RES) : 2];
    casadi_int iw[IW_SZ];
    double w[W_SZ];
    arg[0] = &t;
    res[0] = r;
    res[1] = rd;
    if (c) c->stats[rd ? STA_REFD : STA_REF]++;
    if (rd)
        fastwalk_refd(arg, res, iw, w, 0);
    else
        fastwalk_ref(arg, res, iw, w, 0);
}

static void rhs(Ctx *c, const double *x, const double *r, double couple, double *f) {
    double *res[6] = {f, 0, 0, 0, 0, 0};
    callx(c, 0, x, r, couple, res);
}

/* xdot, Jacobian, d ddq/dt, event values and the boundary-layer distances at the base point (one call; b->r and
 * b->rd must hold the reference at b->te) */
static void base_eval(Ctx *c, Base *b) {
    const double *arg[NARG];
    double *res[NRES];
    casadi_int iw[IW_SZ];
    double w[W_SZ];
    arg[0] = b->x;
    arg[1] = b->r;
    arg[2] = b->rd;
    arg[3] = c->gains;
    arg[4] = &b->couple;
    arg[5] = c->theta;
    res[0] = b->f;
    res[1] = b->jab;
    res[2] = b->ft;
    res[3] = b->ev;
    res[4] = b->sg;
    res[5] = b->dsg;
    c->stats[STA_JACOBIAN]++;
    if (c->same) {
        if (b->couple == 0.0)
            fastwalk_jac0(arg, res, iw, w, 0);
        else
            fastwalk_jac(arg, res, iw, w, 0);
    } else {
        if (b->couple == 0.0)
            fastwalk_jac0_p(arg, res, iw, w, 0);
        else
            fastwalk_jac_p(arg, res, iw, w, 0);
    }
    ground_events(c, b->ev);
}

/* ev = [height, ahead, hip_y, grf_y, foot_vy]; r = NULL: the reference at t is evaluated here */
static void events(Ctx *c, double t, const double *x, const double *r, double couple, double *ev) {
    double *res[6] = {ev, 0, 0, 0, 0, 0}, rt[NR];
    if (!r) {
        reference(c, t, rt, 0);
        r = rt;
    }
    callx(c, 2, x, r, couple, res);
    ground_events(c, ev);
}

static void outputs(Ctx *c, double t, const double *x, const double *r, double couple, double *tau, double *s,
                    double *grf) {
    double *res[6] = {tau, s, grf, 0, 0, 0}, rt[NR];
    if (!r) {
        reference(c, t, rt, 0);
        r = rt;
    }
    callx(c, 3, x, r, couple, res);
}

static void impact(Ctx *c, const double *x, double *xp, double *impulse) {
    const double *arg[fastwalk_impact_SZ_ARG > 2 ? fastwalk_impact_SZ_ARG : 2];
    double *res[fastwalk_impact_SZ_RES > 2 ? fastwalk_impact_SZ_RES : 2];
    casadi_int iw[IW_SZ];
    double w[W_SZ];
    arg[0] = x;
    arg[1] = c->theta;
    res[0] = xp;
    res[1] = impulse;
    fastwalk_impact(arg, res, iw, w, 0);
}

/* LU with partial pivoting of the 5x5 Schur complement S = a I - B - A / a; row-major s[i*NQ+j]. */
typedef struct {
    double s[NQ * NQ], a, ia, idiag[NQ]; /* ia = 1 / a; idiag: the reciprocals of U's diagonal */
    int piv[NQ];
    const double *jab;
} Lin;

/* The factor and the solves multiply by reciprocals (1 / a, U's inverted diagonal) computed once per factor: a
 * Rosenbrock step makes 8 solves of one factor, and a division costs several multiplications. */
static int lin_factor(Ctx *c, Lin *L, const double *jab, double a) {
    int i, j, k;
    const double ia = 1.0 / a;
    L->a = a;
    L->ia = ia;
    L->jab = jab;
    for (i = 0; i < NQ; ++i)
        for (j = 0; j < NQ; ++j)
            L->s[i * NQ + j] = (i == j ? a : 0.0) - jab[i + NQ * (NQ + j)] - jab[i + NQ * j] * ia;
    c->stats[STA_LU]++;
    for (k = 0; k < NQ; ++k) {
        int p = k;
        double m = fabs(L->s[k * NQ + k]);
        for (i = k + 1; i < NQ; ++i)
            if (fabs(L->s[i * NQ + k]) > m) {
                m = fabs(L->s[i * NQ + k]);
                p = i;
            }
        L->piv[k] = p;
        if (m == 0.0 || !isfinite(m)) return -1;
        if (p != k)
            for (j = 0; j < NQ; ++j) {
                double tmp = L->s[k * NQ + j];
                L->s[k * NQ + j] = L->s[p * NQ + j];
                L->s[p * NQ + j] = tmp;
            }
        L->idiag[k] = 1.0 / L->s[k * NQ + k];
        for (i = k + 1; i < NQ; ++i) {
            double l = L->s[i * NQ + k] * L->idiag[k];
            L->s[i * NQ + k] = l;
            for (j = k + 1; j < NQ; ++j) L->s[i * NQ + j] -= l * L->s[k * NQ + j];
        }
    }
    return 0;
}

/* Solve (a I - J) k = r with J = [[0, I], [A, B]]: v = S^-1 (r2 + A r1 / a), u = (r1 + v) / a. */
static void lin_solve(const Lin *L, const double *r, double *k) {
    double v[NQ], ru[NQ];
    int i, j;
    const double ia = L->ia;
    for (j = 0; j < NQ; ++j) ru[j] = r[j] * ia;
    for (i = 0; i < NQ; ++i) {
        double acc = r[NQ + i];
        for (j = 0; j < NQ; ++j) acc += L->jab[i + NQ * j] * ru[j];
        v[i] = acc;
    }
    for (i = 0; i < NQ; ++i) {
        int p = L->piv[i];
        if (p != i) {
            double tmp = v[i];
            v[i] = v[p];
            v[p] = tmp;
        }
    }
    for (i = 0; i < NQ; ++i)
        for (j = 0; j < i; ++j) v[i] -= L->s[i * NQ + j] * v[j];
    for (i = NQ - 1; i >= 0; --i) {
        for (j = i + 1; j < NQ; ++j) v[i] -= L->s[i * NQ + j] * v[j];
        v[i] *= L->idiag[i];
    }
    for (i = 0; i < NQ; ++i) {
        k[NQ + i] = v[i];
        k[i] = (r[i] + v[i]) * ia;
    }
}

/* One Rodas5P step of size h from the base point; returns 0, or -1 if the linear system is singular. The first
 * stage uses f and the Jacobian at the base point (evaluated at te, the right limit after a breakpoint). */
static int ros_step(Ctx *c, const Base *b, double h, Trial *out) {
    Lin L;
    double k[NS][NX], y[NX], f[NX], r[NX], rs[NR];
    const double *x = b->x;
    const double rtol = c->opt[O_RTOL], atol = c->opt[O_ATOL], vf = c->opt[O_VELOCITY_TOL], ih = 1.0 / h;
    double err = 0.0;
    int i, j, st;
    if (lin_factor(c, &L, b->jab, 1.0 / (GAM * h))) return -1;
    for (st = 0; st < NS; ++st) {
        if (st == 0) {
            memcpy(f, b->f, sizeof f);
        } else {
            if (st <= 5) {
                for (i = 0; i < NX; ++i) {
                    double acc = x[i];
                    for (j = 0; j < st; ++j) acc += RA[st][j] * k[j][i];
                    y[i] = acc;
                }
            } else {
                for (i = 0; i < NX; ++i) y[i] += k[st - 1][i];
            }
            if (RCT[st] == 1.0) {
                if (st == 5) { /* the stages at c = 1 share one reference (and the next base point reuses it) */
                    out->t_end = b->t + h;
                    reference(c, out->t_end, out->r, out->rd);
                }
                rhs(c, y, out->r, b->couple, f);
            } else {
                reference(c, b->t + RCT[st] * h, rs, 0);
                rhs(c, y, rs, b->couple, f);
            }
        }
        for (i = 0; i < NX; ++i) {
            double acc = 0.0;
            for (j = 0; j < st; ++j) acc += RC[st][j] * k[j][i];
            r[i] = f[i] + acc * ih + (i >= NQ ? RD[st] * h * b->ft[i - NQ] : 0.0);
        }
        lin_solve(&L, r, k[st]);
    }
    for (i = 0; i < NX; ++i) {
        double sk, e = k[NS - 1][i];
        out->xnew[i] = y[i] + e;
        sk = (atol + rtol * fmax(fabs(x[i]), fabs(out->xnew[i]))) * (i < NQ ? 1.0 : vf);
        err += (e / sk) * (e / sk);
        for (j = 0; j < 3; ++j) {
            double acc = 0.0;
            for (st = 0; st < NS; ++st) acc += RH[j][st] * k[st][i];
            out->d[j][i] = acc;
        }
    }
    out->err = sqrt(err / NX);
    if (!isfinite(out->err)) out->err = INFINITY;
    return 0;
}

static void dense(const Base *b, const Trial *tr, double theta, double *x) {
    const double s1 = 1.0 - theta;
    int i;
    for (i = 0; i < NX; ++i)
        x[i] = b->x[i] * s1 + theta * (tr->xnew[i] + s1 * (tr->d[0][i] + theta * (tr->d[1][i] + theta * tr->d[2][i])));
}

/* ------------------------------------------------------------------------------------------------------------
 * The variational equations (fastwalk_run_sens): the step-to-step map's exact linearisation.
 *
 * Phi(t) = d x(t) / d p, p = [x(0) of the step (NX), gains (NG), the amplitude of a torso couple acting over the
 * disturbance window (1)] (layout SENS_COLUMNS), obeys d/dt Phi = A(t) Phi + B(t), A = d xdot/dx along the walk,
 * B = [0 | d xdot/d gains | d xdot/d couple x window]. It is integrated over every accepted step of the walk
 * with the 3-stage Radau IA method (order 5 like the walk's Rodas5P, L-stable: the boundary layer's fast rate
 * k/phi needs no small steps), A and B evaluated at its nodes on the step's dense output. The integration steps never straddle
 * a jump of A or B: the push's and the disturbance window's ends and t = T are breakpoints, and the driver ends a
 * step at the predicted kink of sat(s_i/phi_i) (|s_i| = phi_i).
 *
 * Why the kinks need no jump correction: sat is continuous, so xdot is continuous (only its derivative A jumps)
 * across |s_i| = phi_i. The saltation matrix of a crossing of a surface where the field jumps from f- to f+ is
 * I + (f+ - f-) n^T / (n^T f-), here I: Phi is continuous and the variational equations with the one-sided A on
 * each side are exact (transversal crossings; a grazing one is not C1, and is not seen on a walking cycle).
 * Touchdown is different: the crossing time t_d of height(x) = 0 moves with p and the state is reset there, so
 *   d t_d/dp = -(height_x Phi) / (height_x f-),   d x-/dp = Phi + f- d t_d/dp,   d x+/dp = Delta_x d x-/dp,
 * with Delta the impact map with the relabelling (eq 7). The next step's clock restarts at 0, so this is the
 * whole step map's derivative at the post-impact section.
 * ------------------------------------------------------------------------------------------------------------ */
#define NPAR SNC_W
typedef struct Sens_ {
    double phi[NX * NPAR]; /* column-major, within the current walking step */
    double d_on, d_off;    /* the couple column's window (step time) */
    double *out;           /* one SNS_W row per recorded step */
    double *mesh;          /* SNM_W rows: Phi along the walk (optional) */
    long cap_mesh, n_mesh;
    int ncols; /* the leading columns advanced: NX (the state's) or NPAR (all) */
} Sens;

/* 3-stage Radau IA (order 5, L-stable). Its nodes are c = 0 and two interior points, never the step's end: a
 * step ends at a breakpoint or just past a predicted kink of sat(s/phi), where A already has the next regime's
 * value; the start (the base point, evaluated at the right limit) has this step's. */
#define NSG 3
static const double RR_C[NSG] = {0.0, 0.3550510257216822, 0.8449489742783178};
static const double RR_A[NSG][NSG] = {{0.1111111111111111, -0.1916383190435099, 0.08052720793239877},
                                      {0.1111111111111111, 0.29207341166522843, -0.048133497054657366},
                                      {0.1111111111111111, 0.5370223859435462, 0.19681547722366044}};
static const double RR_B[NSG] = {0.1111111111111111, 0.5124858261884216, 0.37640306270046725};

static void sens_reset(Sens *sn) {
    int i;
    memset(sn->phi, 0, sizeof sn->phi);
    for (i = 0; i < NX; ++i) sn->phi[i + NX * (SNC_X + i)] = 1.0;
}

static void sens_record(Sens *sn, int step, double t, const double *x, const double *phi) {
    double *row;
    if (!sn->mesh) return;
    if (sn->n_mesh >= sn->cap_mesh) { /* counted, not written: the caller sees n_mesh > cap_mesh */
        sn->n_mesh++;
        return;
    }
    row = sn->mesh + sn->n_mesh * SNM_W;
    row[SNM_STEP] = step;
    row[SNM_T_STEP] = t;
    memcpy(row + SNM_X, x, NX * sizeof(double));
    memcpy(row + SNM_PHI, phi, sizeof sn->phi);
    sn->n_mesh++;
}

/* the accelerations' Jacobians at x: d ddq/dx always, d ddq/d gains and d ddq/d couple when full */
static void var_eval(Ctx *c, int full, const double *x, const double *r, double couple, double *jx, double *jg,
                     double *jc) {
    const double *arg[NARG];
    double *res[NRES];
    casadi_int iw[IW_SZ];
    double w[W_SZ];
    arg[0] = x;
    arg[1] = r;
    arg[2] = c->gains;
    arg[3] = &couple;
    arg[4] = c->theta;
    res[0] = jx;
    res[1] = jg;
    res[2] = jc;
    if (c->same) {
        if (full)
            fastwalk_var(arg, res, iw, w, 0);
        else
            fastwalk_varx(arg, res, iw, w, 0);
    } else {
        if (full)
            fastwalk_var_p(arg, res, iw, w, 0);
        else
            fastwalk_varx_p(arg, res, iw, w, 0);
    }
}

/* Advance Phi over [b->t, b->t + tau] of the accepted step (b, tr) of size hh (tau <= hh: a touchdown inside it).
 * Radau IA stages K_i = A_i (Phi + tau sum_j a_ij K_j) + B_i with A_i = [[0, I], [Jq_i, Jv_i]], B_i = [0; Bv_i]:
 * the top halves are Ku_i = Phi_v + tau sum_j a_ij Kv_j, which leaves the 15x15 system in (Kv_1, Kv_2, Kv_3)
 *   Kv_i - tau^2 sum_l (a^2)_il Jq_i Kv_l - tau sum_l a_il Jv_i Kv_l = Jq_i (Phi_q + tau c_i Phi_v) + Jv_i Phi_v + Bv_i.
 * L-stability matters: with a push gain F0 the layer's rate k/phi reaches 2e5 1/s, tau k/phi >> 1 on the walk's
 * mesh, and an A-stable but not L-stable method (Gauss) would carry an undamped fast mode in Phi.
 * Only the first sn->ncols columns are advanced (the state's alone for Newton on the fixed point). */
static void sens_advance(Ctx *c, const Sens *sn, double *phi, const Base *b, const Trial *tr, double hh,
                         double tau) {
    enum { N3 = NSG * NQ };
    double jx[NSG][NQ * NX], jg[NSG][NQ * NG], jc[NSG][NQ], xn[NX], rn[NR], a2[NSG][NSG];
    double m[N3][N3];
    int piv[N3], i, j, k, l, p;
    const int window = b->t >= sn->d_on && b->t < sn->d_off, full = sn->ncols > NX;
    if (!(tau > 0)) return;
    for (i = 0; i < NSG; ++i) {
        if (i == 0 && !full) { /* c = 0 is the base point, whose Jacobian the step already has */
            memcpy(jx[0], b->jab, sizeof jx[0]);
            continue;
        }
        dense(b, tr, RR_C[i] * tau / hh, xn);
        reference(c, b->te + RR_C[i] * tau, rn, 0);
        var_eval(c, full, xn, rn, b->couple, jx[i], jg[i], jc[i]);
    }
    for (i = 0; i < NSG; ++i)
        for (l = 0; l < NSG; ++l) {
            a2[i][l] = 0.0;
            for (j = 0; j < NSG; ++j) a2[i][l] += RR_A[i][j] * RR_A[j][l];
        }
    for (i = 0; i < NSG; ++i)
        for (k = 0; k < NQ; ++k)
            for (l = 0; l < NSG; ++l)
                for (j = 0; j < NQ; ++j)
                    m[i * NQ + k][l * NQ + j] = (i == l && k == j) - tau * tau * a2[i][l] * jx[i][k + NQ * j]
                                                - tau * RR_A[i][l] * jx[i][k + NQ * (NQ + j)];
    for (k = 0; k < N3; ++k) {
        int q = k;
        double big = fabs(m[k][k]);
        for (i = k + 1; i < N3; ++i)
            if (fabs(m[i][k]) > big) {
                big = fabs(m[i][k]);
                q = i;
            }
        piv[k] = q;
        if (big == 0.0 || !isfinite(big)) {
            for (i = 0; i < NX * NPAR; ++i) phi[i] = NAN;
            return;
        }
        if (q != k)
            for (j = 0; j < N3; ++j) {
                double t = m[k][j];
                m[k][j] = m[q][j];
                m[q][j] = t;
            }
        for (i = k + 1; i < N3; ++i) {
            const double f = m[i][k] / m[k][k];
            m[i][k] = f;
            for (j = k + 1; j < N3; ++j) m[i][j] -= f * m[k][j];
        }
    }
    for (p = 0; p < sn->ncols; ++p) {
        double v[N3], *col = phi + NX * p;
        for (i = 0; i < NSG; ++i)
            for (k = 0; k < NQ; ++k) {
                double acc = 0.0;
                for (j = 0; j < NQ; ++j)
                    acc += jx[i][k + NQ * j] * (col[j] + tau * RR_C[i] * col[NQ + j]) + jx[i][k + NQ * (NQ + j)] * col[NQ + j];
                if (p >= SNC_GAINS && p < SNC_GAINS + NG) acc += jg[i][k + NQ * (p - SNC_GAINS)];
                if (p == SNC_COUPLE && window) acc += jc[i][k];
                v[i * NQ + k] = acc;
            }
        for (i = 0; i < N3; ++i) {
            if (piv[i] != i) {
                const double t = v[i];
                v[i] = v[piv[i]];
                v[piv[i]] = t;
            }
            for (j = 0; j < i; ++j) v[i] -= m[i][j] * v[j];
        }
        for (i = N3 - 1; i >= 0; --i) {
            for (j = i + 1; j < N3; ++j) v[i] -= m[i][j] * v[j];
            v[i] /= m[i][i];
        }
        /* Phi_new = Phi + tau sum_l b_l K_l, with Ku_l = Phi_v + tau sum_j a_lj Kv_j */
        for (k = 0; k < NQ; ++k) {
            double ku = 0.0, kv = 0.0;
            for (l = 0; l < NSG; ++l) {
                double kul = col[NQ + k];
                for (j = 0; j < NSG; ++j) kul += tau * RR_A[l][j] * v[j * NQ + k];
                ku += RR_B[l] * kul;
                kv += RR_B[l] * v[l * NQ + k];
            }
            col[k] += tau * ku;
            col[NQ + k] += tau * kv;
        }
    }
}

/* The touchdown-time correction and the impact's Jacobian at the located pre-impact state x (step time t). */
static void sens_touchdown(Ctx *c, Sens *sn, const double *x, double t, double couple, double *row) {
    const double *arg[fastwalk_touchdown_SZ_ARG > 2 ? fastwalk_touchdown_SZ_ARG : 2];
    double *res[fastwalk_touchdown_SZ_RES > 3 ? fastwalk_touchdown_SZ_RES : 3];
    casadi_int iw[IW_SZ];
    double w[W_SZ], hx[NX], ax[NX], dxp[NX * NX], f[NX], rt[NR], hf = 0.0;
    int k, l, p;
    reference(c, t, rt, 0);
    rhs(c, x, rt, couple, f);
    arg[0] = x;
    arg[1] = c->theta;
    res[0] = hx;
    res[1] = ax;
    res[2] = dxp;
    fastwalk_touchdown(arg, res, iw, w, 0);
    for (k = 0; k < NX; ++k) hf += hx[k] * f[k];
    if (!(hf < 0)) hf = NAN; /* not a transversal downward crossing: no derivative */
    for (p = 0; p < sn->ncols; ++p) {
        const double *col = sn->phi + NX * p;
        double hp = 0.0, dt;
        for (k = 0; k < NX; ++k) hp += hx[k] * col[k];
        dt = -hp / hf;
        row[SNS_DURATION + p] = dt;
        hp = 0.0;
        for (k = 0; k < NX; ++k) {
            row[SNS_DX_MINUS + k + NX * p] = col[k] + f[k] * dt;
            hp += ax[k] * row[SNS_DX_MINUS + k + NX * p];
        }
        row[SNS_LENGTH + p] = hp;
        for (k = 0; k < NX; ++k) {
            double acc = 0.0;
            for (l = 0; l < NX; ++l) acc += dxp[k + NX * l] * row[SNS_DX_MINUS + l + NX * p];
            row[SNS_DX_PLUS + k + NX * p] = acc;
        }
    }
}

/* Event function g (touchdown or stop condition is g crossing from > 0 to <= 0). */
static double evt_g(const Ctx *c, int kind, const double *ev, const double *x) {
    switch (kind) {
    case E_HEIGHT: return ev[EV_HEIGHT];
    case E_HIP: return ev[EV_HIP_Y] - c->opt[O_MIN_HIP_HEIGHT];
    case E_TORSO_FWD: return c->opt[O_MAX_TORSO_ANGLE] - x[X_Q + Q_Q0];
    case E_TORSO_BACK: return c->opt[O_MAX_TORSO_ANGLE] + x[X_Q + Q_Q0];
    case E_TRIP: return -ev[EV_AHEAD];
    default: return ev[EV_GRF_Y];
    }
}

/* g of event `kind` on the dense output of the step (b, tr, h) at tau in [0, h] */
static double g_dense(Ctx *c, const Base *b, const Trial *tr, double h, int kind, double tau) {
    double x[NX], ev[NEV];
    dense(b, tr, tau / h, x);
    events(c, b->t + tau, x, 0, b->couple, ev);
    return evt_g(c, kind, ev, x);
}

/* Locate the crossing of event `kind` in (0, tb] of the accepted step (b, tr) of size h: g = ga > 0 at 0, gb <= 0 at
 * tb <= h (tb < h for a dip that the step's ends do not show, see hidden_dip).
 * 1. the root of g along the step's dense output (Illinois; evaluations of the kinematics only);
 * 2. re-integration from the base point to that time, then chord-Newton steps with the dense output's slope on
 *    re-integrated values (each an accepted-quality Rosenbrock step), inside a bracket kept from both sides, until
 *    the step is below event_tol and the point is on the g <= 0 side (Illinois on re-integrations as a fallback).
 * Returns tau, with the state and the event values there (g <= 0). */
static double locate(Ctx *c, const Base *b, const Trial *tr, int kind, double h, double tb, double ga, double gb,
                     double *xs, double *evs) {
    double lo = 0.0, hi = tb, glo = ga, ghi = gb, tau, slope, d;
    int side = 0, it;
    Trial t2;
    double ev[NEV];
    const double tol = c->opt[O_EVENT_TOL];
    memcpy(xs, tr->xnew, NX * sizeof(double));
    /* 1. on the dense output */
    {
        double dlo = 0.0, dhi = tb, gdl = ga, gdh = gb;
        int dside = 0;
        for (it = 0; it < 60 && dhi - dlo > 1e-3 * tol; ++it) {
            double tt = (gdl * dhi - gdh * dlo) / (gdl - gdh), g;
            if (!(tt > dlo && tt < dhi)) tt = 0.5 * (dlo + dhi);
            g = g_dense(c, b, tr, h, kind, tt);
            if (!isfinite(g)) break;
            if (g > 0) {
                dlo = tt;
                gdl = g;
                if (dside == -1) gdh *= 0.5;
                dside = -1;
            } else {
                dhi = tt;
                gdh = g;
                if (dside == 1) gdl *= 0.5;
                dside = 1;
                if (g == 0.0) break;
            }
        }
        tau = dhi;
        d = fmax(1e-6 * h, 4.0 * tol);
        {
            double ta = fmax(0.0, tau - d), te = fmin(h, tau + d);
            slope = (g_dense(c, b, tr, h, kind, te) - g_dense(c, b, tr, h, kind, ta)) / (te - ta);
        }
    }
    /* 2. on re-integrations */
    for (it = 0; it < 40; ++it) {
        double g, step;
        if (!(tau > lo && tau < hi)) {
            if (tau >= hi && ghi <= 0 && hi - lo <= tol) break;
            tau = (glo * hi - ghi * lo) / (glo - ghi);
            if (!(tau > lo && tau < hi)) tau = 0.5 * (lo + hi);
        }
        /* keep the bracket shrinking from both sides */
        if (tau - lo < 0.25 * tol) tau = lo + 0.5 * tol;
        if (hi - tau < 0.25 * tol) tau = hi - 0.5 * tol;
        c->stats[STA_EVENT_ITERATIONS]++;
        if (ros_step(c, b, tau, &t2)) break;
        events(c, b->t + tau, t2.xnew, t2.r, b->couple, ev);
        g = evt_g(c, kind, ev, t2.xnew);
        if (!isfinite(g)) break;
        if (g > 0) {
            lo = tau;
            glo = g;
            if (side == -1) ghi *= 0.5;
            side = -1;
        } else {
            hi = tau;
            ghi = g;
            memcpy(xs, t2.xnew, NX * sizeof(double));
            memcpy(evs, ev, NEV * sizeof(double));
            if (side == 1) glo *= 0.5;
            side = 1;
        }
        if (hi - lo <= tol || g == 0.0) break;
        step = (slope < 0 && isfinite(slope)) ? -g / slope : NAN;
        if (!isfinite(step)) {
            tau = NAN; /* Illinois next */
            continue;
        }
        if (g <= 0 && fabs(step) <= tol) break; /* converged, on the g <= 0 side */
        if (g > 0) step = fmax(step, 0.5 * tol); /* finish on the g <= 0 side */
        tau += step;
    }
    return hi;
}

typedef struct {
    double *buf;
    int cap, n, dropped;
} Samples;

static void put_sample(Samples *S, double t0, double ts, int step, int kind, const double *x, double couple) {
    double *row;
    int i;
    if (S->n >= S->cap) {
        S->dropped++;
        return;
    }
    row = S->buf + (long)S->n * SMP_W;
    row[SMP_T] = t0 + ts;
    row[SMP_T_STEP] = ts;
    row[SMP_STEP] = step;
    row[SMP_KIND] = kind;
    memcpy(row + SMP_X, x, NX * sizeof(double));
    /* the outputs come on demand (fastwalk_outputs), from the state and the couple the walk integrated with */
    row[SMP_COUPLE] = couple;
    for (i = 0; i < SMP_COUPLE - SMP_TAU; ++i) row[SMP_TAU + i] = NAN;
    S->n++;
}

/* Sample schedule of one step: the uniform grid i*dt_out and the fine grid j*dt_fine in (0, fine_span] (the same
 * times in every step; fastwalk_outputs tabulates the reference there). */
typedef struct {
    long iu, jf, nf;
    double dt, dtf;
} Sched;

static double sched_next(const Sched *q, int *kind) {
    double tu = q->iu * q->dt, tf = q->jf <= q->nf ? q->jf * q->dtf : INFINITY;
    if (tf < tu - 1e-12) {
        *kind = K_FINE;
        return tf;
    }
    *kind = K_GRID;
    return tu;
}

static void sched_pop(Sched *q) {
    double tu = q->iu * q->dt, tf = q->jf <= q->nf ? q->jf * q->dtf : INFINITY;
    if (tf < tu - 1e-12) {
        q->jf++;
    } else {
        q->iu++;
        if (fabs(tf - tu) <= 1e-12) q->jf++;
    }
}

/* The rate of g for the kinds whose rate the state or the event values give: the swing foot's height (its vertical
 * speed) and the torso angle (its rate); 0 for the others. */
static double evt_rate(int kind, const double *ev, const double *x) {
    switch (kind) {
    case E_HEIGHT: return ev[EV_FOOT_VY];
    case E_TORSO_FWD: return -x[X_DQ + Q_Q0];
    case E_TORSO_BACK: return x[X_DQ + Q_Q0];
    default: return 0.0;
    }
}

/* Too far from zero for g to reach it: a dip whose rate goes from r0 < 0 to r1 > 0 over h falls below the ends by
 * about r0^2 h / (2 (r1 - r0)) <= |r0| h / 2 (a parabola); the search runs only where an end is within twice its
 * rate's travel over the step (four times the parabola's), so the torso's turns and the foot's far from the ground
 * cost nothing. */
static int dip_is_shallow(double g0, double r0, double g1, double r1, double h) {
    return g0 > 2.0 * fabs(r0) * h && g1 > 2.0 * fabs(r1) * h;
}

/* A crossing that the accepted step's ends do not show: g > 0 at both ends but its rate turns from negative to
 * positive inside the step, so g has a minimum there and may have dipped below zero and come back (a grazing
 * touchdown, seen only in the dense output). The minimum is the rate's root on the dense output (Illinois); returns
 * the time of the first point found with g <= 0 on the way there, or of the minimum if g <= 0 there (with *g_min),
 * else -1. Costs a few kinematics evaluations, and only in a step whose rate turns upwards. */
static double hidden_dip(Ctx *c, const Base *b, const Trial *tr, int kind, double h, const double *ev_end,
                         double *g_min) {
    double lo = 0.0, hi = h, rlo = evt_rate(kind, b->ev, b->x), rhi = evt_rate(kind, ev_end, tr->xnew), x[NX],
           ev[NEV], tt = 0.0, g;
    int it, side = 0;
    if (!(rlo < 0 && rhi > 0)) return -1.0;
    if (dip_is_shallow(evt_g(c, kind, b->ev, b->x), rlo, evt_g(c, kind, ev_end, tr->xnew), rhi, h)) return -1.0;
    for (it = 0; it < 60 && hi - lo > 1e-3 * c->opt[O_EVENT_TOL]; ++it) {
        double r;
        tt = (rlo * hi - rhi * lo) / (rlo - rhi);
        if (!(tt > lo && tt < hi)) tt = 0.5 * (lo + hi);
        dense(b, tr, tt / h, x);
        events(c, b->t + tt, x, 0, b->couple, ev);
        g = evt_g(c, kind, ev, x);
        if (!(g > 0)) { /* below already: the crossing lies in (0, tt] */
            *g_min = g;
            return isfinite(g) ? tt : -1.0;
        }
        r = evt_rate(kind, ev, x);
        if (!isfinite(r)) return -1.0;
        if (r < 0) {
            lo = tt;
            rlo = r;
            if (side == -1) rhi *= 0.5;
            side = -1;
        } else {
            hi = tt;
            rhi = r;
            if (side == 1) rlo *= 0.5;
            side = 1;
        }
    }
    return -1.0; /* the minimum is above zero */
}

/* The earliest of the event kinds first..N_EVT-1 whose function crosses zero downwards in this step (GRF skipped
 * when pinned): returns its kind (or -1), with its time in *tau_best and the state and event values there. */
static int earliest_crossing(Ctx *c, const Base *b, const Trial *tr, int first, double h, const double *g_prev,
                             const double *gnew, const double *ev, double *tau_best, double *xs, double *evs) {
    int i, kind = -1;
    *tau_best = INFINITY;
    for (i = first; i < N_EVT; ++i) {
        double tau, tb, gb, evi[NEV], xi[NX];
        if (i == E_GRF && c->opt[O_PINNED]) continue;
        if (i == E_TRIP && !c->trip_armed) continue;
        if (g_prev[i] > 0 && gnew[i] <= 0) {
            memcpy(evi, ev, sizeof evi);
            tau = locate(c, b, tr, i, h, h, g_prev[i], gnew[i], xi, evi);
        } else if (g_prev[i] > 0 && gnew[i] > 0 && (tb = hidden_dip(c, b, tr, i, h, ev, &gb)) > 0) {
            c->stats[STA_HIDDEN_CROSSINGS]++;
            memcpy(evi, ev, sizeof evi);
            tau = locate(c, b, tr, i, h, tb, g_prev[i], gb, xi, evi);
        } else {
            continue;
        }
        if (i == E_TRIP && !(evi[EV_HEIGHT] < 0)) continue; /* passed above the ground: no trip */
        if (tau < *tau_best) {
            *tau_best = tau;
            kind = i;
            memcpy(xs, xi, sizeof xi);
            memcpy(evs, evi, sizeof evi);
        }
    }
    return kind;
}

/* Emit the scheduled samples with t_step in [b->t, t_hi] (or [b->t, t_hi) if strict) from the dense output. */
static void emit_between(Ctx *c, Samples *S, Sched *q, const Base *b, const Trial *tr, double h, double t_hi,
                         int strict, double t0, int step) {
    int kind;
    double ts, x[NX];
    if (!c->opt[O_SAMPLES]) return;
    for (;;) {
        ts = sched_next(q, &kind);
        if (ts < b->t - 1e-15) { /* already past (can happen only through rounding) */
            sched_pop(q);
            continue;
        }
        if (strict ? !(ts < t_hi) : !(ts <= t_hi)) break;
        dense(b, tr, (ts - b->t) / h, x);
        put_sample(S, t0, ts, step, kind, x, b->couple);
        if (c->sn && c->sn->mesh) { /* Phi at the sample: a partial Radau step from the step's start */
            double phi[NX * NPAR];
            memcpy(phi, c->sn->phi, sizeof phi);
            sens_advance(c, c->sn, phi, b, tr, h, ts - b->t);
            sens_record(c->sn, step, ts, x, phi);
        }
        sched_pop(q);
    }
}

/* a scuff in progress: its row, and the deepest point seen so far (at the accepted points of the dip) */
typedef struct {
    int active;
    double min_height;
    long index;
} Dip;

int fastwalk_abi_version(void) { return ABI_VERSION; }

/* The sizes this library was compiled with, in the order of workbench.walk.compiled.abi.LAYOUT_CHECK (checked at
 * load; the call struct's size catches a Python side typed from another description). */
int fastwalk_layout(int *out, int n) {
    const int v[] = {ABI_VERSION, NX, NR, NG, NEV, N_OPT, DST_W, TH_W, CNT_W, SMP_W, STP_W, SCF_W, INF_W, STA_W, TRC_W,
                     (int)sizeof(fastwalk_call)};
    const int count = (int)(sizeof v / sizeof v[0]);
    int i;
    for (i = 0; i < n && i < count; ++i) out[i] = v[i];
    return count;
}

static int stop_detail(int kind) {
    return kind == E_HIP ? D_HIP : kind == E_TORSO_FWD ? D_TORSO_FORWARD : kind == E_TORSO_BACK ? D_TORSO_BACKWARD
         : kind == E_TRIP ? D_TRIP : D_GRF;
}

static int stop_status(int kind) {
    return kind == E_GRF ? S_LIFT_OFF : kind == E_TRIP ? S_TRIPPED : S_FELL;
}

/* the reported value: the quantity whose limit was crossed (the swing foot's height for a trip) */
static double stop_value(int kind, const double *ev, const double *x) {
    return kind == E_HIP ? ev[EV_HIP_Y] : kind == E_GRF ? ev[EV_GRF_Y] : kind == E_TRIP ? ev[EV_HEIGHT]
                                                                                   : x[X_Q + Q_Q0];
}

/* Range checks of every input the driver turns into an integer or divides by, and of the pointers it needs
 * (Python checks them first; this keeps the C entry point free of undefined behaviour for any caller). Returns the
 * index of the first bad option (N_OPT + 1 for the disturbance table, N_OPT + 2 for the step count, a capacity or a
 * missing buffer, N_OPT + 4 for theta), or -1. */
static int check_inputs(const fastwalk_call *io) {
    int i;
    const double *opt = io->opt, *dist = io->dist;
    const int positive[] = {O_RTOL, O_ATOL, O_H_INIT, O_H_MAX, O_H_MIN, O_DT_OUT, O_MAX_STEP_TIME, O_MAX_TORSO_ANGLE,
                            O_STEP_TIME, O_EVENT_TOL, O_VELOCITY_TOL};
    if (!io->x0 || !io->gains || !dist || !io->theta || !opt || !io->steps || !io->counts || !io->stats || !io->x_end ||
        (io->cap_scuffs > 0 && !io->scuffs) || (io->cap_samples > 0 && !io->samples))
        return N_OPT + 2;
    for (i = 0; i < N_OPT; ++i)
        if (!isfinite(opt[i])) return i;
    for (i = 0; i < (int)(sizeof positive / sizeof positive[0]); ++i)
        if (!(opt[positive[i]] > 0)) return positive[i];
    if (!(opt[O_IMPACT_WINDOW] >= 0)) return O_IMPACT_WINDOW;
    if (opt[O_IMPACT_WINDOW] > 0 && !(opt[O_DT_FINE] > 0)) return O_DT_FINE;
    if (!(opt[O_MIN_STEP_TIME] >= 0)) return O_MIN_STEP_TIME;
    if (!(opt[O_MAX_STEPS] >= 1 && opt[O_MAX_STEPS] <= 1e15)) return O_MAX_STEPS;
    /* the sample grids' indices are longs */
    if (!(opt[O_MAX_STEP_TIME] / opt[O_DT_OUT] < 1e15)) return O_DT_OUT;
    if (opt[O_IMPACT_WINDOW] > 0 && !(opt[O_IMPACT_WINDOW] / opt[O_DT_FINE] < 1e15)) return O_DT_FINE;
    if (io->n_steps < 1) return N_OPT + 2;
    for (i = 0; i < io->n_steps; ++i) {
        const double *row = dist + (long)i * DST_W;
        if (!(isfinite(row[DST_TORQUE]) && isfinite(row[DST_DURATION]) && isfinite(row[DST_START]) &&
              isfinite(row[DST_RISE]) && row[DST_DURATION] >= 0 && row[DST_START] >= 0 && fabs(row[DST_RISE]) < 1.0))
            return N_OPT + 1;
    }
    for (i = 0; i < TH_W; ++i)
        if (!(isfinite(io->theta[i]) && io->theta[i] > 0)) return N_OPT + 4;
    if (io->n_steps < 1 || io->cap_samples < 0 || io->cap_scuffs < 0 || io->cap_trace < 0 || io->cap_table < 0)
        return N_OPT + 2;
    return -1;
}

/* the refusal of an input out of range: status S_INVALID, the input's index in info[INF_VALUE] */
static int refuse(double *info, int what) {
    memset(info, 0, INF_W * sizeof(double));
    info[INF_STATUS] = S_INVALID;
    info[INF_DETAIL] = D_INVALID;
    info[INF_VALUE] = what;
    return S_INVALID;
}

/* ------------------------------------------------------------------------------------------------------------
 * The walk, in pieces, in the order run_walk calls them. Three records carry the state between them:
 *   Walk    the whole walk: the caller's call, the counters, the records' fill levels, the state at the current
 *           step's start or end, the step size to try next, and the verdict;
 *   Stride  one walking step (touchdown to touchdown): its clock, its push window, the step-size controller's
 *           memory and the event functions' values at the last accepted point;
 *   Attempt one integration step: its end limit (breakpoint or kink), its couple and the accepted trial.
 * ------------------------------------------------------------------------------------------------------------ */
typedef struct {
    Ctx c;
    const fastwalk_call *io;
    Samples S;
    Sched q;
    Dip dip;
    Base bases[2], *b, *bn; /* the integration step's base point and the next one (swapped, never copied) */
    double x[NX], ev[NEV];  /* the state and the event values at the last accepted point */
    double t0, h;           /* walk time of the current step's start; the integration step size to try next */
    int n_scuffs, scuffs_dropped, n_trace;
    int status, detail, stop_step; /* the verdict */
    double value, t_stop, ts_stop;
} Walk;

typedef struct {
    int step;
    double p_on, p_off, torque; /* this step's couple and its window in step time (INFINITY: none) */
    double ts, g_prev[N_EVT];
    long n_acc, n_rej, n_int;
    int at_bp, first, have_base, done; /* at_bp: ts is a jump breakpoint (the base takes its right limit) */
    double h_acc, err_acc;             /* the last accepted step's size and error (Gustafsson's controller) */
} Stride;

typedef struct {
    double tb, h_kink; /* the step's end limit, and the step size to restart with if it ends at a kink */
    double hh, tnew;   /* the size attempted (accepted, at the end) and the step time it reaches */
    double couple;
    int jump, hit, rejected; /* tb is a jump of the right-hand side; the step ends at tb; a trial was rejected */
    Trial tr;
} Attempt;

/* The walk stops in its current step at step time ts with (status, detail); returns 1. */
static int walk_stop(Walk *w, int step, double ts, int status, int detail) {
    w->status = status;
    w->detail = detail;
    w->t_stop = w->t0 + ts;
    w->ts_stop = ts;
    w->stop_step = step;
    return 1;
}

/* Points of the fine sample grid j * dt_fine, j = 1..n, in (0, impact_window] (0 without it); the grid of a step is
 * i * dt_out, i = 0..floor(max_step_time / dt_out) */
static long fine_count(const double *opt) {
    return (opt[O_DT_FINE] > 0 && opt[O_IMPACT_WINDOW] > 0) ? (long)floor(opt[O_IMPACT_WINDOW] / opt[O_DT_FINE] + 1e-9)
                                                             : 0;
}

/* The walk's state before its first step (inputs already checked): the context, the sample record and schedule. */
static void walk_begin(Walk *w, const fastwalk_call *io, Sens *sn) {
    const double *opt = io->opt;
    Sched *q = &w->q;
    memset(w, 0, sizeof *w);
    w->io = io;
    w->c.sn = sn;
    w->c.gains = io->gains;
    w->c.opt = opt;
    w->c.theta = io->theta;
    w->c.same = memcmp(io->theta + TH_PLANT, io->theta + TH_MODEL, PL_W * sizeof(double)) == 0;
    w->b = &w->bases[0];
    w->bn = &w->bases[1];
    w->status = S_COMPLETED;
    w->detail = D_NONE;
    w->S.buf = io->samples;
    w->S.cap = opt[O_SAMPLES] ? io->cap_samples : 0;
    memcpy(w->x, io->x0, sizeof w->x);
    w->h = opt[O_H_INIT];
    io->counts[CNT_STEPS] = 0;
    q->dt = opt[O_DT_OUT];
    q->dtf = opt[O_DT_FINE];
    q->nf = fine_count(opt);
}

/* A scuff starts: its row (or a count of the rows that did not fit), and the dip it begins. */
static void scuff_open(Walk *w, int step, double t, double t_step, double depth, double height, double ahead) {
    double *row;
    if (w->n_scuffs >= w->io->cap_scuffs) {
        w->scuffs_dropped++;
        return;
    }
    row = w->io->scuffs + (long)w->n_scuffs * SCF_W;
    row[SCF_STEP] = step;
    row[SCF_T] = t;
    row[SCF_T_STEP] = t_step;
    row[SCF_DEPTH] = depth;
    row[SCF_AHEAD] = ahead;
    w->dip.active = 1;
    w->dip.min_height = height;
    w->dip.index = w->n_scuffs;
    w->n_scuffs++;
}

/* Verdict at a step's start: a NaN event value, or a stop condition already violated there. Returns 1 if the
 * walk stops. */
static int stop_at_start(Walk *w, const Stride *s) {
    int i;
    for (i = 0; i < N_EVT; ++i)
        if (isnan(s->g_prev[i])) return walk_stop(w, s->step, 0.0, S_DIVERGED, D_NAN);
    for (i = E_HIP; i <= E_GRF; ++i) {
        if (i == E_GRF && w->c.opt[O_PINNED]) continue;
        if (!(s->g_prev[i] > 0)) {
            w->value = stop_value(i, w->ev, w->x);
            return walk_stop(w, s->step, 0.0, stop_status(i), stop_detail(i));
        }
    }
    return 0;
}

/* Start walking step `step` from w->x: its push window, its base point at t_step = 0 (whose evaluation gives the
 * event values), the first sample, the verdict at the start, the guard's arming and the sensitivity's reset.
 * Returns 1 if the walk stops here. */
static int stride_begin(Walk *w, Stride *s, int step) {
    const double *row = w->io->dist + (long)(step - 1) * DST_W;
    /* a couple acts within its own step only: t_step in [p_on, p_off) (a touchdown first ends it), the same window
     * as the CVODES engine's */
    const int pushed = row[DST_TORQUE] != 0.0 && row[DST_DURATION] > 0.0;
    Base *b = w->b;
    Sens *sn = w->c.sn;
    double couple;
    int i;
    memset(s, 0, sizeof *s);
    s->step = step;
    s->p_on = pushed ? row[DST_START] : INFINITY;
    s->p_off = pushed ? row[DST_START] + row[DST_DURATION] : INFINITY;
    s->torque = pushed ? row[DST_TORQUE] : 0.0;
    /* the ground: the foothold this step lands on ahead, the one its swing foot left behind */
    w->c.level_ahead = row[DST_RISE];
    w->c.level_behind = step > 1 ? -row[DST_RISE - DST_W] : 0.0;
    s->first = 1;
    s->err_acc = 1.0;
    w->q.iu = 0;
    w->q.jf = 1;
    w->dip.active = 0;
    couple = (s->ts >= s->p_on && s->ts < s->p_off) ? s->torque : 0.0;
    for (i = 0; i < NX; ++i)
        if (!isfinite(w->x[i])) return walk_stop(w, step, 0.0, S_DIVERGED, D_NAN);
    b->t = b->te = 0.0;
    b->couple = couple;
    memcpy(b->x, w->x, sizeof w->x);
    reference(&w->c, 0.0, b->r, b->rd);
    base_eval(&w->c, b);
    s->have_base = 1;
    memcpy(w->ev, b->ev, sizeof w->ev);
    for (i = 0; i < N_EVT; ++i) s->g_prev[i] = evt_g(&w->c, i, w->ev, w->x);
    if (w->c.opt[O_SAMPLES]) {
        put_sample(&w->S, w->t0, 0.0, step, K_GRID, w->x, couple);
        sched_pop(&w->q);
    }
    if (stop_at_start(w, s)) return 1;
    /* The new swing foot starts on the ground (up to rounding: height >= -GROUND_TOL counts as on it), so the
     * guard is armed as from just above: a dip below the ground from t_step = 0 is a crossing (a scuff behind the
     * stance foot), whatever the sign of the rounding. A foot that starts clearly below the ground behind the
     * stance foot (a user's x0) starts a scuff at t_step = 0; ahead of it the guard arms once the foot is above
     * the ground. */
    if (s->g_prev[E_HEIGHT] >= -GROUND_TOL) {
        if (!(s->g_prev[E_HEIGHT] > 0)) s->g_prev[E_HEIGHT] = DBL_MIN;
    } else if (!(w->ev[EV_AHEAD] > 0)) {
        scuff_open(w, step, w->t0, 0.0, -w->ev[EV_HEIGHT], w->ev[EV_HEIGHT], w->ev[EV_AHEAD]);
    }
    if (sn) {
        sens_reset(sn);
        sens_record(sn, step, 0.0, w->x, sn->phi);
    }
    return 0;
}

/* End the step just past the predicted kink of sat(s_i / phi_i) (linear extrapolation of |s_i| - phi_i; exact in
 * the reaching phase with an exact model), so no step straddles it. */
static void kink_limit(const Walk *w, const Stride *s, Attempt *a) {
    const double *sg = w->b->sg, *dsg = w->b->dsg;
    int i;
    for (i = 0; i < 4; ++i) {
        double tau, hk;
        if (sg[i] == 0.0 || dsg[i] == 0.0 || (sg[i] > 0) == (dsg[i] > 0)) continue;
        tau = -sg[i] / dsg[i];
        if (tau < 1e-10 || !(tau < w->h)) continue;
        tau += fmax(1e-12, 1e-7 * tau);
        /* entering the layer starts a transient exp(-(k/phi) t) in s: the step after the kink starts at a
         * fraction of the transient's time constant phi / |ds/dt| */
        hk = sg[i] > 0 ? KINK_H * w->c.gains[G_PHI + i] / fabs(dsg[i]) : INFINITY;
        if (s->ts + tau < a->tb) {
            a->tb = s->ts + tau;
            a->jump = 0;
            a->h_kink = hk;
        } else if (s->ts + tau == a->tb) {
            a->h_kink = fmin(a->h_kink, hk);
        }
    }
}

/* The next integration step's limit: the first of the maximum step time, the breakpoints (T, the push's ends,
 * the couple column's window) and the next kink; its couple; its base point, unless the last step's end gave it. */
static void plan_step(Walk *w, Stride *s, Attempt *a) {
    const Sens *sn = w->c.sn;
    const double ts = s->ts, T = w->c.opt[O_STEP_TIME];
    double tb = w->c.opt[O_MAX_STEP_TIME];
    memset(a, 0, sizeof *a);
    if (T > ts && T < tb) tb = T;
    if (s->p_on > ts && s->p_on < tb) tb = s->p_on;
    if (s->p_off > ts && s->p_off < tb) tb = s->p_off;
    if (sn && sn->d_on > ts && sn->d_on < tb) tb = sn->d_on; /* B's couple column switches on and off */
    if (sn && sn->d_off > ts && sn->d_off < tb) tb = sn->d_off;
    /* the right-hand side jumps at T (the reference's continuation) and at the push's ends */
    a->jump = tb == T || tb == s->p_on || tb == s->p_off;
    a->couple = (ts >= s->p_on && ts < s->p_off) ? s->torque : 0.0;
    a->tb = tb;
    a->h_kink = INFINITY;
    if (!s->have_base) {
        Base *b = w->b;
        b->t = ts;
        b->te = s->at_bp ? nextafter(ts, INFINITY) : ts;
        b->couple = a->couple;
        memcpy(b->x, w->x, sizeof w->x);
        reference(&w->c, b->te, b->r, b->rd);
        base_eval(&w->c, b);
    }
    s->have_base = 0;
    kink_limit(w, s, a);
}

/* one row of the trace of attempted steps (when asked for) */
static void trace_row(Walk *w, const Stride *s, const Attempt *a) {
    double *row;
    if (!w->io->trace || w->n_trace >= w->io->cap_trace) return;
    row = w->io->trace + (long)w->n_trace * TRC_W;
    row[TRC_T] = w->t0 + s->ts;
    row[TRC_T_STEP] = s->ts;
    row[TRC_H] = a->hh;
    row[TRC_ERR] = a->tr.err;
    row[TRC_ACCEPTED] = a->tr.err <= 1.0;
    row[TRC_STEP] = s->step;
    w->n_trace++;
}

/* The next size after an accepted step: Gustafsson's predictive controller (as in Hairer's RODAS). */
static void accept_size(Walk *w, Stride *s, const Attempt *a) {
    const double e = fmax(a->tr.err, 1e-10), hh = a->hh;
    double fac = fmin(5.0, fmax(1.0 / 6.0, pow(e, ERR_EXP) / 0.9)), hn;
    if (!s->first) {
        double fg = (s->h_acc / hh) * pow(e * e / s->err_acc, ERR_EXP) / 0.9;
        fac = fmax(fac, fmin(5.0, fmax(1.0 / 6.0, fg)));
    }
    hn = hh / fac;
    if (a->rejected && hn > hh) hn = hh; /* no growth right after a rejection */
    /* a step cut short by a breakpoint keeps the size proposed before the cut */
    w->h = a->hit ? fmin(fmax(w->h, hn), a->h_kink) : hn;
    s->first = 0;
    s->h_acc = hh;
    s->err_acc = fmax(1e-2, a->tr.err);
    s->n_acc++;
    w->c.stats[STA_ACCEPTED]++;
}

/* The next size after a rejected step; returns 1 if it is below h_min. */
static int reject_size(Walk *w, const Stride *s, Attempt *a) {
    const double e = a->tr.err;
    double fac = isfinite(e) ? fmin(5.0, fmax(1.0, pow(e, ERR_EXP) / 0.9)) : 10.0;
    if (s->first && isfinite(e)) fac = fmax(fac, 10.0); /* the first guess was far off */
    w->h = a->hh / fac;
    a->rejected = 1;
    return w->h < w->c.opt[O_H_MIN];
}

/* the walk diverges in the integration: the step size concerned is the reported value */
static int step_failed(Walk *w, Stride *s, const Attempt *a, int detail) {
    w->value = a->hh;
    s->done = 1;
    return walk_stop(w, s->step, s->ts, S_DIVERGED, detail);
}

/* Attempt Rosenbrock steps from the base point until one passes the error control (returns 0, with a->tr, a->hh,
 * a->hit and a->tnew), or the walk diverges: too many steps, or a step size below h_min (returns 1). */
static int attempt(Walk *w, Stride *s, Attempt *a) {
    const double hmax = w->c.opt[O_H_MAX], hmin = w->c.opt[O_H_MIN];
    for (;;) {
        if (++s->n_int > (long)w->c.opt[O_MAX_STEPS]) return step_failed(w, s, a, D_MAX_STEPS);
        if (w->h > hmax) w->h = hmax;
        a->hh = w->h;
        a->hit = 0;
        if (s->ts + a->hh >= a->tb - hmin) {
            a->hh = a->tb - s->ts;
            a->hit = 1;
        }
        if (ros_step(&w->c, w->b, a->hh, &a->tr)) a->tr.err = INFINITY;
        trace_row(w, s, a);
        if (a->tr.err <= 1.0) {
            accept_size(w, s, a);
            break;
        }
        s->n_rej++;
        w->c.stats[STA_REJECTED]++;
        if (reject_size(w, s, a)) return step_failed(w, s, a, isfinite(a->tr.err) ? D_UNDERFLOW : D_NAN);
    }
    a->tnew = a->hit ? a->tb : s->ts + a->hh;
    return 0;
}

/* The accepted step's end point: the next base point (one fastwalk_jac call gives its event values too), or at a
 * jump breakpoint the event values of its left limit only (the next base takes the right limit). gnew: the event
 * functions there (a NaN in any, or a state not finite, makes the height's NaN: divergence). Returns whether the
 * end state is finite. */
static int end_point(Walk *w, Stride *s, const Attempt *a, double *gnew) {
    const Trial *tr = &a->tr;
    const double tnew = a->tnew;
    int i, finite = 1;
    for (i = 0; i < NX; ++i)
        if (!isfinite(tr->xnew[i])) finite = 0;
    if (a->hit && a->jump) {
        events(&w->c, tnew, tr->xnew, tnew == tr->t_end ? tr->r : 0, a->couple, w->ev);
    } else if (finite) {
        Base *bn = w->bn;
        bn->t = bn->te = tnew;
        bn->couple = a->couple;
        memcpy(bn->x, tr->xnew, sizeof bn->x);
        if (tnew == tr->t_end) {
            memcpy(bn->r, tr->r, sizeof bn->r);
            memcpy(bn->rd, tr->rd, sizeof bn->rd);
        } else {
            reference(&w->c, tnew, bn->r, bn->rd);
        }
        base_eval(&w->c, bn);
        s->have_base = 1;
        memcpy(w->ev, bn->ev, sizeof w->ev);
    } else {
        for (i = 0; i < NEV; ++i) w->ev[i] = NAN;
    }
    for (i = 0; i < N_EVT; ++i) gnew[i] = evt_g(&w->c, i, w->ev, tr->xnew);
    if (!finite) gnew[E_HEIGHT] = NAN;
    for (i = 0; i < N_EVT; ++i)
        if (isnan(gnew[i])) gnew[E_HEIGHT] = NAN; /* a NaN ground force (or any event value) is divergence */
    return finite;
}

/* The crossing handled in the accepted step: the earliest (-1: none), with its step-time offset *tau and the state
 * and event values there. A dip below the ground behind the stance foot is a scuff, not an impact: it is recorded
 * and the stop conditions (or a trip) later in the same step are looked for. The dip's depth follows the accepted
 * points. */
static int crossing(Walk *w, const Stride *s, const Attempt *a, const double *gnew, double *tau, double *xs,
                    double *evs) {
    Ctx *c = &w->c;
    Dip *dip = &w->dip;
    int kind;
    c->trip_armed = !(s->g_prev[E_HEIGHT] > 0);
    kind = earliest_crossing(c, w->b, &a->tr, 0, a->hh, s->g_prev, gnew, w->ev, tau, xs, evs);
    if (kind == E_HEIGHT && !(evs[EV_AHEAD] > 0)) {
        scuff_open(w, s->step, w->t0 + s->ts + *tau, s->ts + *tau, 0.0, 0.0, evs[EV_AHEAD]);
        c->trip_armed = 1;
        kind = earliest_crossing(c, w->b, &a->tr, E_HIP, a->hh, s->g_prev, gnew, w->ev, tau, xs, evs);
    }
    if (dip->active) {
        if (gnew[E_HEIGHT] < dip->min_height) dip->min_height = gnew[E_HEIGHT];
        if (dip->index < w->io->cap_scuffs) w->io->scuffs[dip->index * SCF_W + SCF_DEPTH] = -dip->min_height;
        if (gnew[E_HEIGHT] >= 0) dip->active = 0;
    }
    return kind;
}

/* A plain accepted step (no crossing): its samples and sensitivity, then the walk moves to its end; the verdict
 * there (divergence, the maximum step time) ends the walk with a stop sample. */
static void plain_step(Walk *w, Stride *s, const Attempt *a, const double *gnew, int finite) {
    Ctx *c = &w->c;
    const double tmax = c->opt[O_MAX_STEP_TIME];
    emit_between(c, &w->S, &w->q, w->b, &a->tr, a->hh, a->tnew, 0, w->t0, s->step);
    if (c->sn) sens_advance(c, c->sn, c->sn->phi, w->b, &a->tr, a->hh, a->hh);
    memcpy(w->x, a->tr.xnew, sizeof w->x);
    memcpy(s->g_prev, gnew, sizeof s->g_prev);
    s->at_bp = a->hit && a->jump;
    s->ts = a->tnew;
    if (s->have_base) { /* the end point's evaluation is the next base */
        Base *tmp = w->b;
        w->b = w->bn;
        w->bn = tmp;
    }
    if (!finite || !isfinite(gnew[E_HEIGHT])) {
        walk_stop(w, s->step, s->ts, S_DIVERGED, D_NAN);
    } else if (s->ts >= tmax) {
        w->value = tmax;
        walk_stop(w, s->step, s->ts, S_NO_TOUCHDOWN, D_MAX_STEP_TIME);
    }
    if (w->status != S_COMPLETED) {
        if (c->opt[O_SAMPLES]) put_sample(&w->S, w->t0, s->ts, s->step, K_STOP, w->x, a->couple);
        s->done = 1;
    }
}

/* Phi up to the touchdown at tau into the accepted step, recorded there, and the step's row of the linearisation. */
static void sens_at_touchdown(Walk *w, const Attempt *a, int step, double tau, double t_ev) {
    Sens *sn = w->c.sn;
    sens_advance(&w->c, sn, sn->phi, w->b, &a->tr, a->hh, tau);
    sens_record(sn, step, t_ev, w->x, sn->phi);
    sens_touchdown(&w->c, sn, w->x, t_ev, w->b->couple, sn->out + (long)(step - 1) * SNS_W);
}

/* Verdict of a touchdown (its row recorded): too early, an impulse not finite, or one that would pull the new
 * stance foot down onto the ground (unless pinned). */
static void touchdown_verdict(Walk *w, int step, double t_ev, const double *row) {
    if (t_ev < w->c.opt[O_MIN_STEP_TIME]) {
        w->value = t_ev;
        walk_stop(w, step, t_ev, S_EARLY_TOUCHDOWN, D_MIN_STEP_TIME);
    } else if (!isfinite(row[STP_IMPULSE]) || !isfinite(row[STP_IMPULSE + 1])) {
        walk_stop(w, step, t_ev, S_DIVERGED, D_NAN);
    } else if (!(row[STP_IMPULSE + 1] > 0) && !w->c.opt[O_PINNED]) {
        w->value = row[STP_IMPULSE + 1];
        walk_stop(w, step, t_ev, S_LIFT_OFF, D_IMPULSE);
    }
}

/* The touchdown at t_ev (tau into the accepted step; w->x the located pre-impact state): its sample, its
 * sensitivity, its row, the impact (w->x becomes the next step's start) and its verdict; the next step's clock
 * starts here. */
static void touchdown(Walk *w, const Stride *s, const Attempt *a, double tau, double t_ev, const double *evs) {
    Ctx *c = &w->c;
    const int step = s->step;
    double *row = w->io->steps + (long)(step - 1) * STP_W;
    if (c->opt[O_SAMPLES]) put_sample(&w->S, w->t0, t_ev, step, K_TOUCHDOWN, w->x, a->couple);
    if (c->sn) sens_at_touchdown(w, a, step, tau, t_ev);
    row[STP_STEP] = step;
    row[STP_T_START] = w->t0;
    row[STP_T_TOUCHDOWN] = w->t0 + t_ev;
    row[STP_DURATION] = t_ev;
    memcpy(row + STP_X_PRE, w->x, NX * sizeof(double));
    impact(c, w->x, row + STP_X_POST, row + STP_IMPULSE);
    row[STP_LENGTH] = evs[EV_AHEAD];
    row[STP_N_ACCEPTED] = (double)s->n_acc;
    row[STP_N_REJECTED] = (double)s->n_rej;
    memcpy(w->x, row + STP_X_POST, sizeof w->x);
    touchdown_verdict(w, step, t_ev, row);
    w->t0 += t_ev;
    w->io->counts[CNT_STEPS] = step;
}

/* A crossing of kind `kind` at tau into the accepted step, which ends the walking step: the samples before it,
 * then a touchdown or a stop (with a stop sample). The next walking step starts with a small step. */
static void event_step(Walk *w, Stride *s, const Attempt *a, int kind, double tau, const double *xs,
                       const double *evs) {
    Ctx *c = &w->c;
    const double t_ev = s->ts + tau;
    emit_between(c, &w->S, &w->q, w->b, &a->tr, a->hh, t_ev, 1, w->t0, s->step);
    memcpy(w->x, xs, sizeof w->x);
    /* the height's crossing is the level's jump at the stance foot (ahead higher than behind) with the foot below
     * the level ahead: the foot has hit the riser, a trip at the passing (the locator converges on the jump) */
    if (kind == E_HEIGHT && c->level_ahead > c->level_behind && evs[EV_HEIGHT] < -GROUND_TOL) kind = E_TRIP;
    if (kind == E_HEIGHT) {
        touchdown(w, s, a, tau, t_ev, evs);
    } else {
        w->value = stop_value(kind, evs, w->x);
        walk_stop(w, s->step, t_ev, stop_status(kind), stop_detail(kind));
        if (c->opt[O_SAMPLES]) put_sample(&w->S, w->t0, t_ev, s->step, K_STOP, w->x, a->couple);
    }
    s->done = 1;
    w->h = c->opt[O_H_INIT];
}

/* One accepted integration step of the walking step s, and what it leads to. */
static void advance(Walk *w, Stride *s) {
    Attempt a;
    double gnew[N_EVT], tau, xs[NX], evs[NEV];
    int finite, kind;
    plan_step(w, s, &a);
    if (attempt(w, s, &a)) return;
    finite = end_point(w, s, &a, gnew);
    kind = crossing(w, s, &a, gnew, &tau, xs, evs);
    if (kind < 0)
        plain_step(w, s, &a, gnew, finite);
    else
        event_step(w, s, &a, kind, tau, xs, evs);
}

/* The verdict and the counts into the caller's buffers; returns the status. */
static int walk_finish(Walk *w) {
    const fastwalk_call *io = w->io;
    double *info = io->info;
    int i;
    if (w->status == S_COMPLETED) {
        w->t_stop = w->t0;
        w->ts_stop = 0.0;
        w->stop_step = io->n_steps;
    }
    if (w->S.dropped) {
        /* never silent: a truncated sample record is reported (the capacity is computed by the caller) */
        w->detail = w->status == S_COMPLETED ? D_SAMPLES_TRUNCATED : w->detail;
    }
    io->counts[CNT_SAMPLES] = w->S.n;
    io->counts[CNT_SCUFFS] = w->n_scuffs;
    io->counts[CNT_TRACE] = w->n_trace;
    info[INF_STATUS] = w->status;
    info[INF_T] = w->t_stop;
    info[INF_T_STEP] = w->ts_stop;
    info[INF_STEP] = w->stop_step;
    info[INF_DETAIL] = w->detail;
    info[INF_VALUE] = w->value;
    info[INF_SAMPLES_DROPPED] = w->S.dropped;
    info[INF_SCUFFS_DROPPED] = w->scuffs_dropped;
    for (i = 0; i < STA_W; ++i) io->stats[i] = w->c.stats[i];
    memcpy(io->x_end, w->x, sizeof w->x);
    return w->status;
}

/* Run a walk (and, with sn, its variational equations): every walking step until the steps are done or the walk
 * stops. See fastwalk_call (fastwalk_layout.h) for the inputs and buffers. Returns the status code. */
static int run_walk(const fastwalk_call *io, Sens *sn) {
    Walk w;
    int step;
    const int bad = check_inputs(io);
    if (bad >= 0) return refuse(io->info, bad);
    walk_begin(&w, io, sn);
    for (step = 1; step <= io->n_steps; ++step) {
        Stride s;
        if (stride_begin(&w, &s, step)) break;
        while (!s.done) advance(&w, &s);
        if (w.status != S_COMPLETED) break;
    }
    return walk_finish(&w);
}

/* A walk: its samples, steps, scuffs and verdict (the sens and mesh members are not read). */
int fastwalk_run(const fastwalk_call *call) {
    if (!call || !call->info) return S_INVALID; /* nowhere to say why */
    return run_walk(call, 0);
}

/* fastwalk_run, with the variational equations: call->sens gets one SNS_W row per recorded step (n_steps rows);
 * call->sens_opt is SENS_OPTIONS (the couple column's window in step time); call->mesh (optional, cap_mesh rows)
 * gets Phi along the walk (SENS_MESH), *call->n_mesh the rows it needed (more than cap_mesh: the rest were not
 * written). A failed Radau solve or a non-transversal touchdown makes that step's row NaN (the caller checks). */
int fastwalk_run_sens(const fastwalk_call *call) {
    const double *so;
    int code;
    Sens sn;
    if (!call || !call->info) return S_INVALID;
    so = call->sens_opt;
    if (!(so && call->sens && call->n_mesh && isfinite(so[SNO_D_START]) && isfinite(so[SNO_D_DURATION]) &&
          so[SNO_D_START] >= 0 && so[SNO_D_DURATION] >= 0 && (so[SNO_COLUMNS] == NX || so[SNO_COLUMNS] == NPAR)))
        return refuse(call->info, N_OPT + 3);
    memset(&sn, 0, sizeof sn);
    sn.d_on = so[SNO_D_DURATION] > 0 ? so[SNO_D_START] : INFINITY;
    sn.d_off = so[SNO_D_DURATION] > 0 ? so[SNO_D_START] + so[SNO_D_DURATION] : INFINITY;
    sn.ncols = (int)so[SNO_COLUMNS];
    sn.out = call->sens;
    sn.mesh = call->mesh;
    sn.cap_mesh = call->mesh ? call->cap_mesh : 0;
    if (call->n_steps > 0) memset(call->sens, 0, (size_t)call->n_steps * SNS_W * sizeof(double));
    code = run_walk(call, &sn);
    *call->n_mesh = sn.n_mesh;
    return code;
}

/* The outputs tau, s and grf of the counts[CNT_SAMPLES] rows of call->samples that a walk on the same call wrote,
 * from each row's step time, state and couple (the law's outputs there, on demand: the walk itself never needs
 * them). The reference at the sample grids' times (the same in every step) is tabulated once in call->ref_table
 * when it has room, else evaluated per row: the same function at the same time, so the same values either way.
 * Returns the rows computed, or -1 for a call without the buffers. */
int fastwalk_outputs(const fastwalk_call *io) {
    Ctx c;
    const double *opt;
    double *tab = 0, dt, dtf;
    long i, n, ng = 0, nf = 0;
    if (!io || !io->samples || !io->counts || !io->gains || !io->theta || !io->opt) return -1;
    opt = io->opt;
    n = io->counts[CNT_SAMPLES];
    if (n < 0 || n > io->cap_samples) return -1;
    memset(&c, 0, sizeof c);
    c.gains = io->gains;
    c.opt = opt;
    c.theta = io->theta;
    c.same = memcmp(io->theta + TH_PLANT, io->theta + TH_MODEL, PL_W * sizeof(double)) == 0;
    dt = opt[O_DT_OUT];
    dtf = opt[O_DT_FINE];
    if (io->ref_table && dt > 0 && opt[O_MAX_STEP_TIME] / dt < 1e15) {
        nf = (dtf > 0 && opt[O_IMPACT_WINDOW] / dtf < 1e15) ? fine_count(opt) : 0;
        ng = (long)floor(opt[O_MAX_STEP_TIME] / dt + 1e-9) + 1;
        if (ng + nf <= io->cap_table && ng + nf <= n) {
            tab = io->ref_table;
            for (i = 0; i < ng; ++i) reference(&c, i * dt, tab + i * NR, 0);
            for (i = 1; i <= nf; ++i) reference(&c, i * dtf, tab + (ng + i - 1) * NR, 0);
        }
    }
    for (i = 0; i < n; ++i) {
        double *row = io->samples + i * SMP_W, rt[NR];
        const double ts = row[SMP_T_STEP];
        const double *r = 0;
        if (tab && row[SMP_KIND] == K_GRID) {
            const long k = lround(ts / dt);
            if (k >= 0 && k < ng && k * dt == ts) r = tab + k * NR;
        } else if (tab && row[SMP_KIND] == K_FINE) {
            const long k = lround(ts / dtf);
            if (k >= 1 && k <= nf && k * dtf == ts) r = tab + (ng + k - 1) * NR;
        }
        if (!r) {
            reference(&c, ts, rt, 0);
            r = rt;
        }
        outputs(&c, ts, row + SMP_X, r, row[SMP_COUPLE], row + SMP_TAU, row + SMP_S, row + SMP_GRF);
    }
    return (int)n;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* Seconds per call of each piece of an integration step (PART_TIMES), each timed over reps calls at the call's
 * start state x0, step time 0.1 and its couple-free variants, as the walk calls them: for workbench bench, whose
 * account of a walk's time multiplies them by the walk's counters. Returns 0, or -1 for a bad call. */
int fastwalk_time_parts(const fastwalk_call *io, int reps, double *seconds) {
    Ctx c;
    Base b;
    Lin L;
    double x[NX], f[NX], ev[NEV], tau[4], sv[4], grf[2], r[NR], rd[NR], k[NX], t0;
    int i, j;
    if (!io || !io->x0 || !io->gains || !io->theta || !io->opt || !seconds || reps < 1) return -1;
    memset(&c, 0, sizeof c);
    c.gains = io->gains;
    c.opt = io->opt;
    c.theta = io->theta;
    c.same = memcmp(io->theta + TH_PLANT, io->theta + TH_MODEL, PL_W * sizeof(double)) == 0;
    memcpy(x, io->x0, sizeof x);
    reference(&c, 0.1, r, rd);
    /* each call's input differs from the last by an ulp's worth, so no call can be skipped */
    t0 = now_s();
    for (i = 0; i < reps; ++i) {
        x[0] += 1e-15;
        rhs(&c, x, r, 0.0, f);
    }
    seconds[PRT_RHS] = (now_s() - t0) / reps;
    memset(&b, 0, sizeof b);
    memcpy(b.r, r, sizeof r);
    memcpy(b.rd, rd, sizeof rd);
    t0 = now_s();
    for (i = 0; i < reps; ++i) {
        x[0] += 1e-15;
        memcpy(b.x, x, sizeof x);
        base_eval(&c, &b);
    }
    seconds[PRT_JACOBIAN] = (now_s() - t0) / reps;
    t0 = now_s();
    for (i = 0; i < reps; ++i) {
        x[0] += 1e-15;
        events(&c, 0.1, x, r, 0.0, ev);
    }
    seconds[PRT_EVENTS] = (now_s() - t0) / reps;
    t0 = now_s();
    for (i = 0; i < reps; ++i) {
        x[0] += 1e-15;
        outputs(&c, 0.1, x, r, 0.0, tau, sv, grf);
    }
    seconds[PRT_OUTPUTS] = (now_s() - t0) / reps;
    t0 = now_s();
    for (i = 0; i < reps; ++i) reference(&c, 0.1 + 1e-12 * i, r, 0);
    seconds[PRT_REF] = (now_s() - t0) / reps;
    t0 = now_s();
    for (i = 0; i < reps; ++i) reference(&c, 0.1 + 1e-12 * i, r, rd);
    seconds[PRT_REFD] = (now_s() - t0) / reps;
    t0 = now_s();
    for (i = 0; i < reps; ++i) {
        if (lin_factor(&c, &L, b.jab, 1.0 / (GAM * (1e-3 + 1e-12 * i)))) return -1;
        for (j = 0; j < NS; ++j) {
            lin_solve(&L, f, k);
            f[0] += 1e-15 * k[0];
        }
    }
    seconds[PRT_LU] = (now_s() - t0) / reps;
    return 0;
}
