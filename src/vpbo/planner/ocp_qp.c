/*
 * Gauss-Newton SQP / real-time iteration for the planner's OCP, with HPIPM
 * called directly on the OCP-structured QP.
 *
 * This file is appended to the generated stage functions (vpbo_stage,
 * vpbo_terminal) and compiled with them into one library. The generator
 * defines the layout before it:
 *   VPBO_NX, VPBO_NU, VPBO_NG, VPBO_NP       sizes of x, u, h and p per stage
 *   VPBO_NOUT, VPBO_NOUT_T                   lengths of the packed outputs
 *   VPBO_OFF_<block>, VPBO_OFFT_<block>      offsets of the packed blocks
 *
 * Each QP is built in the absolute variables (u_k, x_k), linearised at the
 * guess (ubar_k, xbar_k):
 *   x_{k+1} = A x_k + B u_k + (f - A xbar_k - B ubar_k)
 *   cost    0.5 [u;x]' [R S; S' Q] [u;x] + (gu - R ubar - S xbar)' u
 *                                        + (gx - Q xbar - S' ubar)' x
 *   lh - h + C xbar + D ubar <= C x + D u <= uh - h + C xbar + D ubar
 *   lbu <= u_k <= ubu,  x_0 = x0,
 * with infinite bounds replaced by +-VPBO_INF. x_0 is not a variable of the
 * QP (HPIPM's stage 0 has no states): its terms move into the first stage's
 * dynamics offset, input gradient and row bounds, which spares the interior
 * point the two-sided box x0 <= x_0 <= x0 (and its iterations to close it). The guess is HPIPM's primal
 * warm start. All arrays are column-major: X (nx, N+1), U (nu, N), P (np, N+1).
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

#define VPBO_INF 1e8

typedef struct {
    int N;
    struct d_ocp_qp_dim dim;
    struct d_ocp_qp qp;
    struct d_ocp_qp_sol sol;
    struct d_ocp_qp_ipm_arg arg;
    struct d_ocp_qp_ipm_ws ws;
    void *mem[5];  /* HPIPM's memory: dim, qp, sol, arg, ws (64-byte aligned) */
    void *raw[5];  /* the allocations behind mem */
    double *out;   /* packed stage outputs: N * VPBO_NOUT + VPBO_NOUT_T */
    double *Xn;    /* new states (nx, N+1) */
    double *Un;    /* new inputs (nu, N) */
    double *lg;    /* lower bounds of the general rows (ng, N) */
    double *ug;    /* upper bounds of the general rows (ng, N) */
    double *b;     /* dynamics offsets (nx, N) */
    double lbu[VPBO_NU], ubu[VPBO_NU];
    casadi_int *iw;
    casadi_real *w;
} vpbo_qp_mem;

/* A monotonic clock [s] (for the profile of a solve in info[6..9]). */
static double vpbo_now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double) t.tv_sec + 1e-9 * (double) t.tv_nsec;
}

static double vpbo_clip(double v) {
    return v > VPBO_INF ? VPBO_INF : (v < -VPBO_INF ? -VPBO_INF : v);
}

/* A zeroed block of size bytes aligned to 64 bytes; *raw receives the pointer to free. */
static void *vpbo_aligned(hpipm_size_t size, void **raw) {
    char *p = calloc(1, (size_t) size + 64);
    *raw = p;
    if (p == NULL) return NULL;
    return p + (64 - ((size_t) p % 64)) % 64;
}

/* y += M x for a column-major (r, c) matrix M. */
static void vpbo_gemv(int r, int c, const double *M, const double *x, double *y) {
    for (int j = 0; j < c; ++j) {
        double xj = x[j];
        for (int i = 0; i < r; ++i) y[i] += M[i + j * r] * xj;
    }
}

/* y += M' x for a column-major (r, c) matrix M (x has r entries, y has c). */
static void vpbo_gemv_t(int r, int c, const double *M, const double *x, double *y) {
    for (int j = 0; j < c; ++j) {
        double acc = 0.0;
        for (int i = 0; i < r; ++i) acc += M[i + j * r] * x[i];
        y[j] += acc;
    }
}

CASADI_SYMBOL_EXPORT void vpbo_qp_free(vpbo_qp_mem *m) {
    if (m == NULL) return;
    for (int i = 0; i < 5; ++i) free(m->raw[i]);
    free(m->out);
    free(m->Xn);
    free(m->Un);
    free(m->lg);
    free(m->ug);
    free(m->b);
    free(m->iw);
    free(m->w);
    free(m);
}

/*
 * A solver for horizon N with input bounds lbu, ubu (nu,) and HPIPM's
 * settings: mode (0 speed_abs, 1 speed, 2 balance, 3 robust), iteration
 * limit and the tolerances on the stationarity, equality, inequality and
 * complementarity residuals. Returns NULL when memory is short, when the
 * HPIPM loaded at run time does not match the headers compiled against, or
 * when the stage functions need more arguments than are passed to them.
 */
CASADI_SYMBOL_EXPORT vpbo_qp_mem *vpbo_qp_new(int N, const double *lbu, const double *ubu, int mode,
                                              int iter_max, double tol_stat, double tol_eq,
                                              double tol_ineq, double tol_comp) {
    int nx[N + 1], nu[N + 1], nbx[N + 1], nbu[N + 1], ng[N + 1], ns[N + 1];
    int idxbu[VPBO_NU];
    casadi_int sz_arg, sz_res, sz_iw, sz_w, t_iw, t_w;
    vpbo_qp_mem *m;
    /* The structs below are embedded by value with the sizes of the headers compiled against;
       a different HPIPM loaded at run time would disagree. */
    if (sizeof(struct d_ocp_qp_dim) != d_ocp_qp_dim_strsize() || sizeof(struct d_ocp_qp) != d_ocp_qp_strsize() ||
        sizeof(struct d_ocp_qp_sol) != d_ocp_qp_sol_strsize() ||
        sizeof(struct d_ocp_qp_ipm_arg) != d_ocp_qp_ipm_arg_strsize() ||
        sizeof(struct d_ocp_qp_ipm_ws) != d_ocp_qp_ipm_ws_strsize()) {
        return NULL;
    }
    /* The stage functions are called with 4 (terminal: 3) inputs and 1 output and no more. */
    vpbo_stage_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > 4 || sz_res > 1) return NULL;
    vpbo_terminal_work(&sz_arg, &sz_res, &t_iw, &t_w);
    if (sz_arg > 3 || sz_res > 1) return NULL;
    m = calloc(1, sizeof(vpbo_qp_mem));
    if (m == NULL) return NULL;
    m->N = N;
    for (int k = 0; k <= N; ++k) {
        nx[k] = k == 0 ? 0 : VPBO_NX; /* x_0 = x0 is eliminated */
        nu[k] = k < N ? VPBO_NU : 0;
        nbx[k] = 0;
        nbu[k] = k < N ? VPBO_NU : 0;
        ng[k] = k < N ? VPBO_NG : 0;
        ns[k] = 0;
    }
    m->mem[0] = vpbo_aligned(d_ocp_qp_dim_memsize(N), &m->raw[0]);
    if (m->mem[0] == NULL) goto fail;
    d_ocp_qp_dim_create(N, &m->dim, m->mem[0]);
#ifdef VPBO_HPIPM_NSBX /* HPIPM from 0.1.3 counts the soft constraints per kind */
    d_ocp_qp_dim_set_all(nx, nu, nbx, nbu, ng, ns, ns, ns, &m->dim);
#else
    d_ocp_qp_dim_set_all(nx, nu, nbx, nbu, ng, ns, &m->dim);
#endif

    m->mem[1] = vpbo_aligned(d_ocp_qp_memsize(&m->dim), &m->raw[1]);
    m->mem[2] = vpbo_aligned(d_ocp_qp_sol_memsize(&m->dim), &m->raw[2]);
    m->mem[3] = vpbo_aligned(d_ocp_qp_ipm_arg_memsize(&m->dim), &m->raw[3]);
    if (m->mem[1] == NULL || m->mem[2] == NULL || m->mem[3] == NULL) goto fail;
    d_ocp_qp_create(&m->dim, &m->qp, m->mem[1]);
    d_ocp_qp_sol_create(&m->dim, &m->sol, m->mem[2]);
    d_ocp_qp_ipm_arg_create(&m->dim, &m->arg, m->mem[3]);
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode) mode, &m->arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &m->arg);
    d_ocp_qp_ipm_arg_set_tol_stat(&tol_stat, &m->arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tol_eq, &m->arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tol_ineq, &m->arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol_comp, &m->arg);
    {
        int warm = 1;
        d_ocp_qp_ipm_arg_set_warm_start(&warm, &m->arg);
    }
    m->mem[4] = vpbo_aligned(d_ocp_qp_ipm_ws_memsize(&m->dim, &m->arg), &m->raw[4]);
    if (m->mem[4] == NULL) goto fail;
    d_ocp_qp_ipm_ws_create(&m->dim, &m->arg, &m->ws, m->mem[4]);

    for (int i = 0; i < VPBO_NU; ++i) {
        idxbu[i] = i;
        m->lbu[i] = vpbo_clip(lbu[i]);
        m->ubu[i] = vpbo_clip(ubu[i]);
    }
    for (int k = 0; k < N; ++k) {
        d_ocp_qp_set_idxbu(k, idxbu, &m->qp);
        d_ocp_qp_set_lbu(k, m->lbu, &m->qp);
        d_ocp_qp_set_ubu(k, m->ubu, &m->qp);
    }

    m->out = malloc(sizeof(double) * (N * VPBO_NOUT + VPBO_NOUT_T));
    m->Xn = malloc(sizeof(double) * VPBO_NX * (N + 1));
    m->Un = malloc(sizeof(double) * VPBO_NU * (N > 0 ? N : 1));
    m->lg = malloc(sizeof(double) * VPBO_NG * (N > 0 ? N : 1));
    m->ug = malloc(sizeof(double) * VPBO_NG * (N > 0 ? N : 1));
    m->b = malloc(sizeof(double) * VPBO_NX * (N > 0 ? N : 1));
    m->iw = malloc(sizeof(casadi_int) * (size_t) ((sz_iw > t_iw ? sz_iw : t_iw) + 1));
    m->w = malloc(sizeof(casadi_real) * (size_t) ((sz_w > t_w ? sz_w : t_w) + 1));
    if (!m->out || !m->Xn || !m->Un || !m->lg || !m->ug || !m->b || !m->iw || !m->w) goto fail;
    return m;
fail:
    vpbo_qp_free(m);
    return NULL;
}

/*
 * Evaluate the stage functions at the guess and load the QP into HPIPM.
 * Returns 0, or 1 when any QP data is NaN or infinite (bounds may be
 * infinite), in which case HPIPM must not be called.
 */
static int vpbo_qp_load(vpbo_qp_mem *m, const double *x0, const double *X, const double *U,
                        const double *P, const double *q, double *t_eval) {
    const int N = m->N;
    double t0 = vpbo_now();
    double r[VPBO_NU], qv[VPBO_NX];
    int finite = 1;
    for (int i = 0; i < VPBO_NX; ++i) finite &= isfinite(x0[i]) != 0;
    for (int k = 0; k <= N; ++k) {
        const double *xk = X + k * VPBO_NX;
        double *o = m->out + k * VPBO_NOUT;
        if (k < N) {
            const casadi_real *arg[4] = {xk, U + k * VPBO_NU, P + k * VPBO_NP, q};
            casadi_real *res[1] = {o};
            vpbo_stage(arg, res, m->iw, m->w, 0);
        } else {
            const casadi_real *arg[3] = {xk, P + k * VPBO_NP, q};
            casadi_real *res[1] = {o};
            vpbo_terminal(arg, res, m->iw, m->w, 0);
        }
    }
    *t_eval += vpbo_now() - t0;
    for (int k = 0; k < N; ++k) {
        const double *xk = X + k * VPBO_NX, *uk = U + k * VPBO_NU;
        double *o = m->out + k * VPBO_NOUT;
        double *b = m->b + k * VPBO_NX, *lg = m->lg + k * VPBO_NG, *ug = m->ug + k * VPBO_NG;
        double lin[VPBO_NG];
        /* dynamics offset b = f - A xbar - B ubar */
        for (int i = 0; i < VPBO_NX; ++i) b[i] = 0.0;
        vpbo_gemv(VPBO_NX, VPBO_NX, o + VPBO_OFF_A, xk, b);
        vpbo_gemv(VPBO_NX, VPBO_NU, o + VPBO_OFF_B, uk, b);
        for (int i = 0; i < VPBO_NX; ++i) b[i] = o[VPBO_OFF_F + i] - b[i];
        /* gradients at the origin of the absolute variables */
        for (int i = 0; i < VPBO_NU; ++i) r[i] = 0.0;
        for (int i = 0; i < VPBO_NX; ++i) qv[i] = 0.0;
        vpbo_gemv(VPBO_NU, VPBO_NU, o + VPBO_OFF_R, uk, r);
        vpbo_gemv(VPBO_NU, VPBO_NX, o + VPBO_OFF_S, xk, r);
        vpbo_gemv(VPBO_NX, VPBO_NX, o + VPBO_OFF_Q, xk, qv);
        vpbo_gemv_t(VPBO_NU, VPBO_NX, o + VPBO_OFF_S, uk, qv);
        for (int i = 0; i < VPBO_NU; ++i) r[i] = o[VPBO_OFF_GU + i] - r[i];
        for (int i = 0; i < VPBO_NX; ++i) qv[i] = o[VPBO_OFF_GX + i] - qv[i];
        /* general rows */
        for (int i = 0; i < VPBO_NG; ++i) lin[i] = 0.0;
        vpbo_gemv(VPBO_NG, VPBO_NX, o + VPBO_OFF_C, xk, lin);
        vpbo_gemv(VPBO_NG, VPBO_NU, o + VPBO_OFF_D, uk, lin);
        for (int i = 0; i < VPBO_NG; ++i) {
            double shift = lin[i] - o[VPBO_OFF_H + i];
            lg[i] = vpbo_clip(o[VPBO_OFF_LH + i] + shift);
            ug[i] = vpbo_clip(o[VPBO_OFF_UH + i] + shift);
            /* bounds may be infinite, never NaN */
            finite &= isfinite(shift) && !isnan(o[VPBO_OFF_LH + i]) && !isnan(o[VPBO_OFF_UH + i]);
        }
        /* Every matrix entry and every value of the stage enters b, r or q (a NaN or an
           infinity in A, B, Q, S, R propagates through the products), and C, D, h enter shift. */
        for (int i = 0; i < VPBO_NX; ++i) finite &= isfinite(b[i]) && isfinite(qv[i]);
        for (int i = 0; i < VPBO_NU; ++i) finite &= isfinite(r[i]) != 0;
        d_ocp_qp_set_B(k, o + VPBO_OFF_B, &m->qp);
        d_ocp_qp_set_R(k, o + VPBO_OFF_R, &m->qp);
        d_ocp_qp_set_D(k, o + VPBO_OFF_D, &m->qp);
        d_ocp_qp_sol_set_u(k, (double *) uk, &m->sol);
        if (k == 0) {
            /* x_0 = x0 = xbar_0 is no variable of the QP: A x0, S x0 and C x0 move into b, r
               and the bounds of the rows, which cancels their terms in xbar_0 and leaves
               b = f - B ubar, r = gu - R ubar and the bounds lh - h + D ubar (b, lg and ug
               keep the full form for vpbo_qp_measure, where x_0 = x0). */
            double b0[VPBO_NX], r0[VPBO_NU], l0[VPBO_NG], u0[VPBO_NG];
            for (int i = 0; i < VPBO_NX; ++i) b0[i] = 0.0;
            for (int i = 0; i < VPBO_NU; ++i) r0[i] = 0.0;
            for (int i = 0; i < VPBO_NG; ++i) lin[i] = 0.0;
            vpbo_gemv(VPBO_NX, VPBO_NU, o + VPBO_OFF_B, uk, b0);
            vpbo_gemv(VPBO_NU, VPBO_NU, o + VPBO_OFF_R, uk, r0);
            vpbo_gemv(VPBO_NG, VPBO_NU, o + VPBO_OFF_D, uk, lin);
            for (int i = 0; i < VPBO_NX; ++i) b0[i] = o[VPBO_OFF_F + i] - b0[i];
            for (int i = 0; i < VPBO_NU; ++i) r0[i] = o[VPBO_OFF_GU + i] - r0[i];
            for (int i = 0; i < VPBO_NG; ++i) {
                double shift = lin[i] - o[VPBO_OFF_H + i];
                l0[i] = vpbo_clip(o[VPBO_OFF_LH + i] + shift);
                u0[i] = vpbo_clip(o[VPBO_OFF_UH + i] + shift);
            }
            d_ocp_qp_set_b(k, b0, &m->qp);
            d_ocp_qp_set_r(k, r0, &m->qp);
            d_ocp_qp_set_lg(k, l0, &m->qp);
            d_ocp_qp_set_ug(k, u0, &m->qp);
        } else {
            d_ocp_qp_set_A(k, o + VPBO_OFF_A, &m->qp);
            d_ocp_qp_set_b(k, b, &m->qp);
            d_ocp_qp_set_Q(k, o + VPBO_OFF_Q, &m->qp);
            d_ocp_qp_set_S(k, o + VPBO_OFF_S, &m->qp);
            d_ocp_qp_set_q(k, qv, &m->qp);
            d_ocp_qp_set_r(k, r, &m->qp);
            d_ocp_qp_set_C(k, o + VPBO_OFF_C, &m->qp);
            d_ocp_qp_set_lg(k, lg, &m->qp);
            d_ocp_qp_set_ug(k, ug, &m->qp);
            d_ocp_qp_sol_set_x(k, (double *) xk, &m->sol);
        }
    }
    {
        const double *xN = X + N * VPBO_NX;
        double *o = m->out + N * VPBO_NOUT;
        for (int i = 0; i < VPBO_NX; ++i) qv[i] = 0.0;
        vpbo_gemv(VPBO_NX, VPBO_NX, o + VPBO_OFFT_Q, xN, qv);
        for (int i = 0; i < VPBO_NX; ++i) {
            qv[i] = o[VPBO_OFFT_GX + i] - qv[i];
            finite &= isfinite(qv[i]) != 0;
        }
        d_ocp_qp_set_Q(N, o + VPBO_OFFT_Q, &m->qp);
        d_ocp_qp_set_q(N, qv, &m->qp);
        d_ocp_qp_sol_set_x(N, (double *) xN, &m->sol);
    }
    return finite ? 0 : 1;
}

/*
 * Model cost of the QP solution, the step's max-norm and the largest
 * violation of the QP's constraints, for the solution in (Xn, Un); all
 * three are NaN when the solution is not finite.
 */
static void vpbo_qp_measure(vpbo_qp_mem *m, const double *x0, const double *X, const double *U,
                            double *cost, double *step, double *viol) {
    const int N = m->N;
    double c = 0.0, s = 0.0, v = 0.0;
    int finite = 1;
    for (int k = 0; k <= N; ++k) {
        const double *o = m->out + k * VPBO_NOUT;
        const double *xn = m->Xn + k * VPBO_NX;
        double dx[VPBO_NX], hx[VPBO_NX];
        for (int i = 0; i < VPBO_NX; ++i) {
            dx[i] = xn[i] - X[k * VPBO_NX + i];
            finite &= isfinite(dx[i]) != 0;
            s = fmax(s, fabs(dx[i]));
            hx[i] = 0.0;
        }
        if (k == N) {
            c += o[VPBO_OFFT_L];
            vpbo_gemv(VPBO_NX, VPBO_NX, o + VPBO_OFFT_Q, dx, hx);
            for (int i = 0; i < VPBO_NX; ++i) c += (o[VPBO_OFFT_GX + i] + 0.5 * hx[i]) * dx[i];
            break;
        }
        const double *un = m->Un + k * VPBO_NU, *xnext = m->Xn + (k + 1) * VPBO_NX;
        double du[VPBO_NU], hu[VPBO_NU], dyn[VPBO_NX], row[VPBO_NG];
        for (int i = 0; i < VPBO_NU; ++i) {
            du[i] = un[i] - U[k * VPBO_NU + i];
            finite &= isfinite(du[i]) != 0;
            s = fmax(s, fabs(du[i]));
            hu[i] = 0.0;
            v = fmax(v, fmax(m->lbu[i] - un[i], un[i] - m->ubu[i]));
        }
        /* H d = [Q dx + S' du; S dx + R du] */
        vpbo_gemv(VPBO_NX, VPBO_NX, o + VPBO_OFF_Q, dx, hx);
        vpbo_gemv_t(VPBO_NU, VPBO_NX, o + VPBO_OFF_S, du, hx);
        vpbo_gemv(VPBO_NU, VPBO_NX, o + VPBO_OFF_S, dx, hu);
        vpbo_gemv(VPBO_NU, VPBO_NU, o + VPBO_OFF_R, du, hu);
        c += o[VPBO_OFF_L];
        for (int i = 0; i < VPBO_NX; ++i) c += (o[VPBO_OFF_GX + i] + 0.5 * hx[i]) * dx[i];
        for (int i = 0; i < VPBO_NU; ++i) c += (o[VPBO_OFF_GU + i] + 0.5 * hu[i]) * du[i];
        for (int i = 0; i < VPBO_NX; ++i) dyn[i] = m->b[k * VPBO_NX + i] - xnext[i];
        vpbo_gemv(VPBO_NX, VPBO_NX, o + VPBO_OFF_A, xn, dyn);
        vpbo_gemv(VPBO_NX, VPBO_NU, o + VPBO_OFF_B, un, dyn);
        for (int i = 0; i < VPBO_NX; ++i) v = fmax(v, fabs(dyn[i]));
        for (int i = 0; i < VPBO_NG; ++i) row[i] = 0.0;
        vpbo_gemv(VPBO_NG, VPBO_NX, o + VPBO_OFF_C, xn, row);
        vpbo_gemv(VPBO_NG, VPBO_NU, o + VPBO_OFF_D, un, row);
        for (int i = 0; i < VPBO_NG; ++i) {
            v = fmax(v, fmax(m->lg[k * VPBO_NG + i] - row[i], row[i] - m->ug[k * VPBO_NG + i]));
        }
    }
    for (int i = 0; i < VPBO_NX; ++i) v = fmax(v, fabs(m->Xn[i] - x0[i]));
    finite &= isfinite(c) != 0;
    *cost = finite ? c : NAN;
    *step = finite ? s : NAN;
    *viol = finite ? v : NAN;
}

/*
 * Up to max_iter QPs from the guess (X, U), which are overwritten with each
 * QP's solution (x_0 is reset to x0 before each). Stops early when the
 * step's max-norm is below tol. info receives: model cost, step, constraint
 * violation, QPs solved, HPIPM status of the last QP, HPIPM iterations in
 * total, and the wall time [s] spent in the stage functions (with their
 * Jacobians), in loading the QP into HPIPM, in HPIPM's solve, and in
 * reading and measuring the solution. Returns 0, or 1 when the QP data or its solution is not finite: the
 * measures are then NaN and (X, U) keep the last finite iterate.
 */
CASADI_SYMBOL_EXPORT int vpbo_qp_solve(vpbo_qp_mem *m, const double *x0, double *X, double *U,
                                       const double *P, const double *q, int max_iter, double tol,
                                       double *info) {
    const int N = m->N;
    double cost = NAN, step = NAN, viol = NAN;
    int iters = 0, status = 0, ipm_total = 0, bad = 0;
    double t_eval = 0.0, t_load = 0.0, t_ipm = 0.0, t_sol = 0.0, t0, t1;
    for (int it = 0; it < max_iter; ++it) {
        int ipm_iter = 0, failed;
        for (int i = 0; i < VPBO_NX; ++i) X[i] = x0[i];
        iters += 1;
        t0 = vpbo_now();
        failed = vpbo_qp_load(m, x0, X, U, P, q, &t_eval);
        t1 = vpbo_now();
        t_load += t1 - t0;
        if (failed) {
            status = 3;
            bad = 1;
            cost = step = viol = NAN;
            break;
        }
        d_ocp_qp_ipm_solve(&m->qp, &m->sol, &m->arg, &m->ws);
        t0 = vpbo_now();
        t_ipm += t0 - t1;
        d_ocp_qp_ipm_get_status(&m->ws, &status);
        d_ocp_qp_ipm_get_iter(&m->ws, &ipm_iter);
        ipm_total += ipm_iter;
        for (int k = 0; k <= N; ++k) {
            if (k > 0) d_ocp_qp_sol_get_x(k, &m->sol, m->Xn + k * VPBO_NX);
            else memcpy(m->Xn, x0, sizeof(double) * VPBO_NX);
            if (k < N) d_ocp_qp_sol_get_u(k, &m->sol, m->Un + k * VPBO_NU);
        }
        vpbo_qp_measure(m, x0, X, U, &cost, &step, &viol);
        t_sol += vpbo_now() - t0;
        if (status == 3 || !isfinite(step)) {
            /* NaN in HPIPM's iterates: the workspace keeps them, so start it afresh. */
            d_ocp_qp_ipm_ws_create(&m->dim, &m->arg, &m->ws, m->mem[4]);
            cost = step = viol = NAN;
            bad = 1;
            break;
        }
        memcpy(X, m->Xn, sizeof(double) * VPBO_NX * (N + 1));
        memcpy(U, m->Un, sizeof(double) * VPBO_NU * N);
        if (step < tol) break;
    }
    info[0] = cost;
    info[1] = step;
    info[2] = viol;
    info[3] = iters;
    info[4] = status;
    info[5] = ipm_total;
    info[6] = t_eval;
    info[7] = t_load - t_eval;
    info[8] = t_ipm;
    info[9] = t_sol;
    return bad;
}
