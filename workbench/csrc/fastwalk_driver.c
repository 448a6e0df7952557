/* The hybrid walk of the five-link biped stepped in compiled code (driver of workbench/fastwalk.py).
 *
 * Compiled together with the CasADi-generated "fastwalk_model.c" (header "fastwalk_model.h"), which provides
 *   fastwalk_rhs(t, x, gains, couple)    -> xdot (10)
 *   fastwalk_jac(t, x, gains, couple)    -> xdot (10), [d ddq/dq, d ddq/ddq] (5x10, column-major), d ddq/dt (5)
 *   fastwalk_evt(t, x, gains, couple)    -> [height, ahead, hip_y, grf_y]
 *   fastwalk_out(t, x, gains, couple)    -> tau (4), s (4), grf (2)
 *   fastwalk_sig(t, x, gains, xdot)      -> |s| - phi (4), its rate along xdot (4)
 *   fastwalk_impact(x)                   -> x_plus (10), impulse (2)
 *
 * Integrator: Rodas5P (Steinebach 2023: 8 stages, order 5 with an embedded order 4, stiffly accurate, L-stable,
 * and unlike RODAS4 free of most of the order reduction on Prothero-Robinson-type problems, which is what the
 * boundary layer's fast, time-varying manifold s = 0 is) with the exact Jacobian, an RMS error norm with
 * atol + rtol max(|x|, |x_new|), a predictive (Gustafsson) step-size controller and the method's order-4 dense
 * output. The top half of the
 * Jacobian is [0 I] (xdot = [dq, ddq]), so (I/(gamma h) - J) is solved through a 5x5 Schur complement.
 * Events (touchdown, scuff, fall, lift-off) are located by re-integrating the accepted step with a shorter step
 * (the same Jacobian) inside an Illinois bracket, so the located state is as accurate as an accepted step.
 *
 * No allocation: every work array lives on the stack; the function is re-entrant (thread-safe).
 * Layouts of the output arrays are documented in fastwalk.py (FastWalk docstring); keep the two in sync.
 */
#include <math.h>
#include <string.h>

#include "fastwalk_model.h"

#define NX 10
#define NQ 5

/* options (double array) */
enum {
    O_RTOL, O_ATOL, O_H0, O_HMAX, O_HMIN, O_DT_OUT, O_FINE_SPAN, O_DT_FINE, O_TMAX, O_TMIN, O_HIP_MIN, O_Q0_MAX,
    O_PINNED, O_T_REF, O_EVT_TOL, O_MAX_INT, O_SAMPLES, N_OPT
};
/* status codes */
enum { S_COMPLETED, S_FELL, S_LIFT_OFF, S_NO_TOUCHDOWN, S_EARLY_TOUCHDOWN, S_DIVERGED, S_BUFFER };
/* detail codes of info[4] */
enum {
    D_NONE, D_HIP, D_TORSO_FWD, D_TORSO_BACK, D_GRF, D_TMAX, D_TMIN, D_NAN, D_UNDERFLOW, D_MAX_INT, D_SAMPLES,
    D_SCUFFS
};
/* sample kinds */
enum { K_GRID, K_FINE, K_TOUCHDOWN, K_STOP };
/* event kinds */
enum { E_HEIGHT, E_HIP, E_TORSO_FWD, E_TORSO_BACK, E_GRF, N_EVT };

#define SAMPLE_W 24 /* t, t_step, step, kind, x(10), tau(4), s(4), grf(2) */
#define STEP_W 29   /* step, t_start, t_touchdown, duration, x_pre(10), x_post(10), impulse(2), length, n_acc, n_rej */
#define SCUFF_W 5   /* step, t, t_step, depth, ahead */
#define INFO_W 8    /* status, t, t_step, step, detail, value, n_samples_dropped, n_scuffs_dropped */
#define STATS_W 8   /* accepted, rejected, rhs, jac, lu, out, evt, event iterations */
#define TRACE_W 6   /* t, t_step, h, err, accepted, step (one row per attempted integration step) */

#define MAXI(a, b) ((a) > (b) ? (a) : (b))
#define W_SZ MAXI(MAXI(MAXI(fastwalk_rhs_SZ_W, fastwalk_jac_SZ_W), MAXI(fastwalk_evt_SZ_W, fastwalk_out_SZ_W)), \
                  MAXI(MAXI(fastwalk_impact_SZ_W, fastwalk_sig_SZ_W), 1))
#define IW_SZ MAXI(MAXI(MAXI(fastwalk_rhs_SZ_IW, fastwalk_jac_SZ_IW), MAXI(fastwalk_evt_SZ_IW, fastwalk_out_SZ_IW)), \
                   MAXI(MAXI(fastwalk_impact_SZ_IW, fastwalk_sig_SZ_IW), 1))
#define ARG_SZ MAXI(MAXI(fastwalk_rhs_SZ_ARG, fastwalk_jac_SZ_ARG), MAXI(fastwalk_evt_SZ_ARG, fastwalk_out_SZ_ARG))
#define RES_SZ MAXI(MAXI(fastwalk_rhs_SZ_RES, fastwalk_jac_SZ_RES), MAXI(fastwalk_evt_SZ_RES, fastwalk_out_SZ_RES))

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

typedef struct {
    const double *gains;
    const double *opt;
    casadi_int iw[IW_SZ];
    double w[W_SZ];
    long stats[STATS_W];
} Ctx;

/* Jacobian data at the start of a step */
typedef struct {
    double t, te, couple; /* te: evaluation time of the first stage (right limit after a breakpoint) */
    double x[NX], f[NX], jab[NQ * 2 * NQ], ft[NQ];
} Base;

typedef struct {
    double xnew[NX], d[3][NX];
    double err;
} Trial;

static int call4(Ctx *c, int which, double t, const double *x, double couple, double **res) {
    const double *arg[ARG_SZ > 4 ? ARG_SZ : 4];
    double *r[RES_SZ > 4 ? RES_SZ : 4];
    int i;
    arg[0] = &t;
    arg[1] = x;
    arg[2] = c->gains;
    arg[3] = &couple;
    for (i = 0; i < 4; ++i) r[i] = res[i];
    switch (which) {
    case 0: c->stats[2]++; return fastwalk_rhs(arg, r, c->iw, c->w, 0);
    case 1: c->stats[3]++; return fastwalk_jac(arg, r, c->iw, c->w, 0);
    case 2: c->stats[6]++; return fastwalk_evt(arg, r, c->iw, c->w, 0);
    default: c->stats[5]++; return fastwalk_out(arg, r, c->iw, c->w, 0);
    }
}

static void rhs(Ctx *c, double t, const double *x, double couple, double *f) {
    double *res[4] = {f, 0, 0, 0};
    call4(c, 0, t, x, couple, res);
}

static void jacobian(Ctx *c, Base *b) {
    double *res[4] = {b->f, b->jab, b->ft, 0};
    call4(c, 1, b->te, b->x, b->couple, res);
}

/* ev = [height, ahead, hip_y, grf_y] */
static void events(Ctx *c, double t, const double *x, double couple, double *ev) {
    double *res[4] = {ev, 0, 0, 0};
    call4(c, 2, t, x, couple, res);
}

static void outputs(Ctx *c, double t, const double *x, double couple, double *tau, double *s, double *grf) {
    double *res[4] = {tau, s, grf, 0};
    call4(c, 3, t, x, couple, res);
}

static void impact(Ctx *c, const double *x, double *xp, double *impulse) {
    const double *arg[fastwalk_impact_SZ_ARG > 1 ? fastwalk_impact_SZ_ARG : 1];
    double *res[fastwalk_impact_SZ_RES > 2 ? fastwalk_impact_SZ_RES : 2];
    arg[0] = x;
    res[0] = xp;
    res[1] = impulse;
    fastwalk_impact(arg, res, c->iw, c->w, 0);
}

/* sigma = |s| - phi and its rate along f at the base point */
static void sliding(Ctx *c, const Base *b, double *sigma, double *dsigma) {
    const double *arg[fastwalk_sig_SZ_ARG > 4 ? fastwalk_sig_SZ_ARG : 4];
    double *res[fastwalk_sig_SZ_RES > 2 ? fastwalk_sig_SZ_RES : 2];
    arg[0] = &b->te;
    arg[1] = b->x;
    arg[2] = c->gains;
    arg[3] = b->f;
    res[0] = sigma;
    res[1] = dsigma;
    fastwalk_sig(arg, res, c->iw, c->w, 0);
}

/* LU with partial pivoting of the 5x5 Schur complement S = a I - B - A / a; row-major s[i*NQ+j]. */
typedef struct {
    double s[NQ * NQ], a;
    int piv[NQ];
    const double *jab;
} Lin;

static int lin_factor(Ctx *c, Lin *L, const double *jab, double a) {
    int i, j, k;
    L->a = a;
    L->jab = jab;
    for (i = 0; i < NQ; ++i)
        for (j = 0; j < NQ; ++j)
            L->s[i * NQ + j] = (i == j ? a : 0.0) - jab[i + NQ * (NQ + j)] - jab[i + NQ * j] / a;
    c->stats[4]++;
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
        for (i = k + 1; i < NQ; ++i) {
            double l = L->s[i * NQ + k] / L->s[k * NQ + k];
            L->s[i * NQ + k] = l;
            for (j = k + 1; j < NQ; ++j) L->s[i * NQ + j] -= l * L->s[k * NQ + j];
        }
    }
    return 0;
}

/* Solve (a I - J) k = r with J = [[0, I], [A, B]]: v = S^-1 (r2 + A r1 / a), u = (r1 + v) / a. */
static void lin_solve(const Lin *L, const double *r, double *k) {
    double v[NQ];
    int i, j;
    const double a = L->a;
    for (i = 0; i < NQ; ++i) {
        double acc = r[NQ + i];
        for (j = 0; j < NQ; ++j) acc += L->jab[i + NQ * j] * r[j] / a;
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
        v[i] /= L->s[i * NQ + i];
    }
    for (i = 0; i < NQ; ++i) {
        k[NQ + i] = v[i];
        k[i] = (r[i] + v[i]) / a;
    }
}

/* One Rodas5P step of size h from the base point; returns 0, or -1 if the linear system is singular. The first
 * stage uses f and the Jacobian at the base point (evaluated at te, the right limit after a breakpoint). */
static int ros_step(Ctx *c, const Base *b, double h, Trial *out) {
    Lin L;
    double k[NS][NX], y[NX], f[NX], r[NX];
    const double *x = b->x;
    const double rtol = c->opt[O_RTOL], atol = c->opt[O_ATOL];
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
            rhs(c, b->t + RCT[st] * h, y, b->couple, f);
        }
        for (i = 0; i < NX; ++i) {
            double acc = 0.0;
            for (j = 0; j < st; ++j) acc += RC[st][j] * k[j][i];
            r[i] = f[i] + acc / h + (i >= NQ ? RD[st] * h * b->ft[i - NQ] : 0.0);
        }
        lin_solve(&L, r, k[st]);
    }
    for (i = 0; i < NX; ++i) {
        double sk, e = k[NS - 1][i];
        out->xnew[i] = y[i] + e;
        sk = atol + rtol * fmax(fabs(x[i]), fabs(out->xnew[i]));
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

/* Event function g (touchdown or stop condition is g crossing from > 0 to <= 0). */
static double evt_g(const Ctx *c, int kind, const double *ev, const double *x) {
    switch (kind) {
    case E_HEIGHT: return ev[0];
    case E_HIP: return ev[2] - c->opt[O_HIP_MIN];
    case E_TORSO_FWD: return c->opt[O_Q0_MAX] - x[4];
    case E_TORSO_BACK: return c->opt[O_Q0_MAX] + x[4];
    default: return ev[3];
    }
}

/* Locate the crossing of event `kind` in (0, h] by re-integration (Illinois). ga > 0 at 0, gb <= 0 at h.
 * Returns tau, and the state and event values there. */
static double locate(Ctx *c, const Base *b, int kind, double h, double ga, double gb, const double *xb,
                     const double *evb, double *xs, double *evs) {
    double lo = 0.0, hi = h, glo = ga, ghi = gb;
    int side = 0, it;
    Trial tr;
    double ev[4];
    const double tol = c->opt[O_EVT_TOL];
    memcpy(xs, xb, NX * sizeof(double));
    memcpy(evs, evb, 4 * sizeof(double));
    for (it = 0; it < 100 && hi - lo > tol; ++it) {
        double tau = (glo * hi - ghi * lo) / (glo - ghi), g;
        if (!(tau > lo && tau < hi)) tau = 0.5 * (lo + hi);
        /* keep the bracket shrinking from both sides */
        if (tau - lo < 0.25 * tol) tau = lo + 0.5 * tol;
        if (hi - tau < 0.25 * tol) tau = hi - 0.5 * tol;
        c->stats[7]++;
        if (ros_step(c, b, tau, &tr)) break;
        events(c, b->t + tau, tr.xnew, b->couple, ev);
        g = evt_g(c, kind, ev, tr.xnew);
        if (!isfinite(g)) break;
        if (g > 0) {
            lo = tau;
            glo = g;
            if (side == -1) ghi *= 0.5;
            side = -1;
        } else {
            hi = tau;
            ghi = g;
            memcpy(xs, tr.xnew, NX * sizeof(double));
            memcpy(evs, ev, 4 * sizeof(double));
            if (side == 1) glo *= 0.5;
            side = 1;
            if (g == 0.0) break;
        }
    }
    return hi;
}

typedef struct {
    double *buf;
    int cap, n, dropped;
} Samples;

static void put_sample(Ctx *c, Samples *S, double t0, double ts, int step, int kind, const double *x,
                       double couple) {
    double *row;
    if (S->n >= S->cap) {
        S->dropped++;
        return;
    }
    row = S->buf + (long)S->n * SAMPLE_W;
    row[0] = t0 + ts;
    row[1] = ts;
    row[2] = step;
    row[3] = kind;
    memcpy(row + 4, x, NX * sizeof(double));
    outputs(c, ts, x, couple, row + 14, row + 18, row + 22);
    S->n++;
}

/* Sample schedule of one step: the uniform grid i*dt_out and the fine grid j*dt_fine in (0, fine_span]. */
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

/* Emit the scheduled samples with t_step in (t_lo, t_hi] (or [.., t_hi) if strict) from the dense output. */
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
        put_sample(c, S, t0, ts, step, kind, x, b->couple);
        sched_pop(q);
    }
}

typedef struct {
    int active;
    double min_height;
    long index;
} Dip;

int fastwalk_abi_version(void) { return 2; }

/* Run a walk. See FastWalk (fastwalk.py) for every argument's layout. Returns the status code. */
int fastwalk_run(const double *x0, const double *gains, const double *push, const double *opt, int n_steps,
                 double *samples, int cap_samples, double *steps_out, double *scuffs, int cap_scuffs, int *counts,
                 double *info, long *stats, double *x_end, double *trace, int cap_trace) {
    Ctx c;
    Samples S;
    Base b;
    Trial tr;
    Sched q;
    Dip dip;
    double x[NX], ev[4], t0 = 0.0;
    const double T = opt[O_T_REF], tmax = opt[O_TMAX], hmax = opt[O_HMAX], hmin = opt[O_HMIN];
    const double p_mag = push[0], p_dur = push[1], p_off = push[3];
    const int p_step = (int)push[2];
    double p_on_w = INFINITY, p_off_w = INFINITY; /* push window in walk time */
    int status = S_COMPLETED, detail = D_NONE, step, n_scuffs = 0, scuffs_dropped = 0, i, n_trace = 0;
    double value = 0.0, t_stop = 0.0, ts_stop = 0.0, h;
    int stop_step = 0;

    memset(&c, 0, sizeof c);
    c.gains = gains;
    c.opt = opt;
    S.buf = samples;
    S.cap = opt[O_SAMPLES] ? cap_samples : 0;
    S.n = 0;
    S.dropped = 0;
    memcpy(x, x0, sizeof x);
    h = opt[O_H0];

    for (step = 1; step <= n_steps; ++step) {
        double ts = 0.0, g_prev[N_EVT], p_on_s, p_off_s;
        long n_acc = 0, n_rej = 0, n_int = 0;
        int at_bp = 0, done = 0, first = 1;
        double h_acc = 0.0, err_acc = 1.0;
        if (step == p_step && p_mag != 0.0 && p_dur > 0.0) {
            p_on_w = t0 + p_off;
            p_off_w = p_on_w + p_dur;
        }
        p_on_s = p_on_w - t0;
        p_off_s = p_off_w - t0;
        q.iu = 0;
        q.jf = 1;
        q.dt = opt[O_DT_OUT];
        q.dtf = opt[O_DT_FINE];
        q.nf = (opt[O_DT_FINE] > 0 && opt[O_FINE_SPAN] > 0) ? (long)floor(opt[O_FINE_SPAN] / opt[O_DT_FINE] + 1e-9)
                                                            : 0;
        dip.active = 0;
        {
            double couple = (ts >= p_on_s && ts < p_off_s) ? p_mag : 0.0;
            for (i = 0; i < NX; ++i)
                if (!isfinite(x[i])) {
                    status = S_DIVERGED;
                    detail = D_NAN;
                }
            if (status != S_COMPLETED) {
                t_stop = t0;
                ts_stop = 0.0;
                stop_step = step;
                break;
            }
            events(&c, ts, x, couple, ev);
            for (i = 0; i < N_EVT; ++i) g_prev[i] = evt_g(&c, i, ev, x);
            if (c.opt[O_SAMPLES]) {
                int kind;
                sched_next(&q, &kind);
                put_sample(&c, &S, t0, 0.0, step, K_GRID, x, couple);
                sched_pop(&q);
            }
            /* a stop condition already violated at the start of the step */
            for (i = E_HIP; i < N_EVT; ++i) {
                if (i == E_GRF && opt[O_PINNED]) continue;
                if (!(g_prev[i] > 0)) {
                    status = i == E_GRF ? S_LIFT_OFF : S_FELL;
                    detail = i == E_HIP ? D_HIP : i == E_TORSO_FWD ? D_TORSO_FWD : i == E_TORSO_BACK ? D_TORSO_BACK : D_GRF;
                    value = i == E_HIP ? ev[2] : i == E_GRF ? ev[3] : x[4];
                    break;
                }
            }
            if (status != S_COMPLETED) {
                t_stop = t0;
                ts_stop = 0.0;
                stop_step = step;
                break;
            }
            if (g_prev[E_HEIGHT] < 0) {
                dip.active = 0; /* starts below the ground: not a crossing */
            }
        }

        while (!done) {
            double tb = tmax, hh = 0.0, couple, gnew[N_EVT], tau_best = INFINITY, evs[4], xs[NX];
            int hit, kind_best = -1, rejected = 0;
            double h_kink = INFINITY;
            if (T > ts && T < tb) tb = T;
            if (p_on_s > ts && p_on_s < tb) tb = p_on_s;
            if (p_off_s > ts && p_off_s < tb) tb = p_off_s;
            couple = (ts >= p_on_s && ts < p_off_s) ? p_mag : 0.0;
            b.t = ts;
            b.te = at_bp ? nextafter(ts, INFINITY) : ts;
            b.couple = couple;
            memcpy(b.x, x, sizeof x);
            jacobian(&c, &b);
            {
                /* end the step just past the predicted kink of sat(s_i / phi_i) (linear extrapolation of
                 * |s_i| - phi_i; exact in the reaching phase with an exact model), so no step straddles it */
                double sg[4], dsg[4];
                sliding(&c, &b, sg, dsg);
                for (i = 0; i < 4; ++i) {
                    double tau;
                    if (sg[i] == 0.0 || dsg[i] == 0.0 || (sg[i] > 0) == (dsg[i] > 0)) continue;
                    tau = -sg[i] / dsg[i];
                    if (tau < 1e-10 || !(tau < h)) continue;
                    tau += fmax(1e-12, 1e-7 * tau);
                    if (ts + tau < tb) {
                        tb = ts + tau;
                        /* entering the layer starts a transient exp(-(k/phi) t) in s: the step after the kink
                         * starts at the transient's time constant phi / |ds/dt| */
                        h_kink = sg[i] > 0 ? 0.5 * gains[16 + i] / fabs(dsg[i]) : INFINITY;
                    } else if (ts + tau == tb) {
                        h_kink = fmin(h_kink, sg[i] > 0 ? 0.5 * gains[16 + i] / fabs(dsg[i]) : INFINITY);
                    }
                }
            }
            /* attempt steps until one is accepted */
            for (;;) {
                if (++n_int > (long)opt[O_MAX_INT]) {
                    status = S_DIVERGED;
                    detail = D_MAX_INT;
                    break;
                }
                if (h > hmax) h = hmax;
                hh = h;
                hit = 0;
                if (ts + hh >= tb - hmin) {
                    hh = tb - ts;
                    hit = 1;
                }
                {
                    int ok = ros_step(&c, &b, hh, &tr) == 0;
                    if (!ok) tr.err = INFINITY;
                    if (trace && n_trace < cap_trace) {
                        double *row = trace + (long)n_trace * TRACE_W;
                        row[0] = t0 + ts;
                        row[1] = ts;
                        row[2] = hh;
                        row[3] = tr.err;
                        row[4] = tr.err <= 1.0;
                        row[5] = step;
                        n_trace++;
                    }
                }
                if (tr.err <= 1.0) {
                    /* accepted: Gustafsson's predictive controller (as in Hairer's RODAS) */
                    const double e = fmax(tr.err, 1e-10);
                    double fac = fmin(5.0, fmax(1.0 / 6.0, pow(e, ERR_EXP) / 0.9)), hn;
                    if (!first) {
                        double fg = (h_acc / hh) * pow(e * e / err_acc, ERR_EXP) / 0.9;
                        fac = fmax(fac, fmin(5.0, fmax(1.0 / 6.0, fg)));
                    }
                    hn = hh / fac;
                    if (rejected && hn > hh) hn = hh; /* no growth right after a rejection */
                    /* a step cut short by a breakpoint keeps the size proposed before the cut */
                    h = hit ? fmin(fmax(h, hn), h_kink) : hn;
                    first = 0;
                    h_acc = hh;
                    err_acc = fmax(1e-2, tr.err);
                    n_acc++;
                    c.stats[0]++;
                    break;
                }
                {
                    const double e = tr.err;
                    double fac = isfinite(e) ? fmin(5.0, fmax(1.0, pow(e, ERR_EXP) / 0.9)) : 10.0;
                    if (first && isfinite(e)) fac = fmax(fac, 10.0); /* the first guess was far off */
                    h = hh / fac;
                    rejected = 1;
                    n_rej++;
                    c.stats[1]++;
                    if (h < hmin) {
                        status = S_DIVERGED;
                        detail = isfinite(e) ? D_UNDERFLOW : D_NAN;
                        break;
                    }
                }
            }
            if (status != S_COMPLETED) {
                t_stop = t0 + ts;
                ts_stop = ts;
                stop_step = step;
                value = hh;
                break;
            }
            {
                double tnew = hit ? tb : ts + hh;
                events(&c, tnew, tr.xnew, couple, ev);
                for (i = 0; i < N_EVT; ++i) gnew[i] = evt_g(&c, i, ev, tr.xnew);
                for (i = 0; i < NX; ++i)
                    if (!isfinite(tr.xnew[i])) gnew[0] = NAN;
                /* crossings in this step: the earliest one is handled */
                for (i = 0; i < N_EVT; ++i) {
                    double tau, evi[4], xi[NX];
                    if (i == E_GRF && opt[O_PINNED]) continue;
                    if (!(g_prev[i] > 0 && gnew[i] <= 0)) continue;
                    tau = locate(&c, &b, i, hh, g_prev[i], gnew[i], tr.xnew, ev, xi, evi);
                    if (tau < tau_best) {
                        tau_best = tau;
                        kind_best = i;
                        memcpy(xs, xi, sizeof xs);
                        memcpy(evs, evi, sizeof evs);
                    }
                }
                /* a dip below the ground behind the stance foot is a scuff, not an impact */
                if (kind_best == E_HEIGHT && !(evs[1] > 0)) {
                    if (n_scuffs < cap_scuffs) {
                        double *row = scuffs + (long)n_scuffs * SCUFF_W;
                        row[0] = step;
                        row[1] = t0 + ts + tau_best;
                        row[2] = ts + tau_best;
                        row[3] = 0.0;
                        row[4] = evs[1];
                        dip.active = 1;
                        dip.min_height = 0.0;
                        dip.index = n_scuffs;
                        n_scuffs++;
                    } else {
                        scuffs_dropped++;
                    }
                    /* is there a stop condition later in the same step? */
                    kind_best = -1;
                    tau_best = INFINITY;
                    for (i = E_HIP; i < N_EVT; ++i) {
                        double tau, evi[4], xi[NX];
                        if (i == E_GRF && opt[O_PINNED]) continue;
                        if (!(g_prev[i] > 0 && gnew[i] <= 0)) continue;
                        tau = locate(&c, &b, i, hh, g_prev[i], gnew[i], tr.xnew, ev, xi, evi);
                        if (tau < tau_best) {
                            tau_best = tau;
                            kind_best = i;
                            memcpy(xs, xi, sizeof xs);
                            memcpy(evs, evi, sizeof evs);
                        }
                    }
                }
                if (dip.active) {
                    if (gnew[E_HEIGHT] < dip.min_height) dip.min_height = gnew[E_HEIGHT];
                    if (dip.index < cap_scuffs) scuffs[dip.index * SCUFF_W + 3] = -dip.min_height;
                    if (gnew[E_HEIGHT] >= 0) dip.active = 0;
                }
                if (kind_best < 0) {
                    /* a plain accepted step */
                    emit_between(&c, &S, &q, &b, &tr, hh, tnew, 0, t0, step);
                    memcpy(x, tr.xnew, sizeof x);
                    memcpy(g_prev, gnew, sizeof g_prev);
                    at_bp = hit;
                    ts = tnew;
                    if (!isfinite(gnew[0])) {
                        status = S_DIVERGED;
                        detail = D_NAN;
                    } else if (ts >= tmax) {
                        status = S_NO_TOUCHDOWN;
                        detail = D_TMAX;
                        value = tmax;
                    }
                    if (status != S_COMPLETED) {
                        t_stop = t0 + ts;
                        ts_stop = ts;
                        stop_step = step;
                        if (c.opt[O_SAMPLES]) put_sample(&c, &S, t0, ts, step, K_STOP, x, couple);
                        done = 1;
                    }
                    continue;
                }
                /* an event at ts + tau_best */
                {
                    double t_ev = ts + tau_best;
                    emit_between(&c, &S, &q, &b, &tr, hh, t_ev, 1, t0, step);
                    memcpy(x, xs, sizeof x);
                    if (kind_best == E_HEIGHT) {
                        double *row = steps_out + (long)(step - 1) * STEP_W;
                        if (c.opt[O_SAMPLES]) put_sample(&c, &S, t0, t_ev, step, K_TOUCHDOWN, x, couple);
                        row[0] = step;
                        row[1] = t0;
                        row[2] = t0 + t_ev;
                        row[3] = t_ev;
                        memcpy(row + 4, x, NX * sizeof(double));
                        impact(&c, x, row + 14, row + 24);
                        row[26] = evs[1];
                        row[27] = (double)n_acc;
                        row[28] = (double)n_rej;
                        memcpy(x, row + 14, sizeof x);
                        if (t_ev < opt[O_TMIN]) {
                            status = S_EARLY_TOUCHDOWN;
                            detail = D_TMIN;
                            value = t_ev;
                            t_stop = t0 + t_ev;
                            ts_stop = t_ev;
                            stop_step = step;
                        }
                        t0 += t_ev;
                        counts[1] = step;
                    } else {
                        status = kind_best == E_GRF ? S_LIFT_OFF : S_FELL;
                        detail = kind_best == E_HIP ? D_HIP : kind_best == E_TORSO_FWD ? D_TORSO_FWD
                               : kind_best == E_TORSO_BACK ? D_TORSO_BACK : D_GRF;
                        value = kind_best == E_HIP ? evs[2] : kind_best == E_GRF ? evs[3] : x[4];
                        t_stop = t0 + t_ev;
                        ts_stop = t_ev;
                        stop_step = step;
                        if (c.opt[O_SAMPLES]) put_sample(&c, &S, t0, t_ev, step, K_STOP, x, couple);
                    }
                    done = 1;
                    /* the first step after an impact starts small */
                    h = opt[O_H0];
                }
            }
        }
        if (status != S_COMPLETED) break;
    }
    if (status == S_COMPLETED) {
        t_stop = t0;
        ts_stop = 0.0;
        stop_step = n_steps;
    }
    if (S.dropped) {
        /* never silent: a truncated sample record is reported (the capacity is computed by the caller) */
        detail = status == S_COMPLETED ? D_SAMPLES : detail;
    }
    counts[0] = S.n;
    counts[2] = n_scuffs;
    counts[3] = n_trace;
    info[0] = status;
    info[1] = t_stop;
    info[2] = ts_stop;
    info[3] = stop_step;
    info[4] = detail;
    info[5] = value;
    info[6] = S.dropped;
    info[7] = scuffs_dropped;
    for (i = 0; i < STATS_W; ++i) stats[i] = c.stats[i];
    memcpy(x_end, x, sizeof x);
    return status;
}
