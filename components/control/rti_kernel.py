"""The RTI's numeric step compiled (the fast path of ``components.control.nmpc_rti``).

From Python the condensed QP's preparation and feedback are some sixty numpy operations a
step, each costing a few microseconds of call overhead on arrays of tens of entries: most of
an RTI step. Here they are C functions compiled together with the generated linearisation
``rti_lin`` into one library of the disk cache (``codegen``), working on memory the caller
owns: the preparation (stage loads, Jacobians, condensing, H, the gradient's constant part,
bounds and rows; ``SOURCE``) and the feedback (gradient and row bounds at the new inputs,
DAQP's working set, the expansion of the QP's solution). The arithmetic is the numpy path's
(``nmpc_rti.RtiOcp``), summed in another order: the two agree to rounding (tested).

DAQP through its C API (``QP_SOURCE``, :class:`Qp`): CasADi ships DAQP's headers and library
(the version its ``conic`` plugin uses), and the library links to them, so that H's
factorisation is one call in the preparation and the whole feedback (working set, QP data,
DAQP's warm-started solve, expansion, multipliers) one call after the measurement. Where
CasADi has no DAQP the library is built without it and the QP goes through the daqp package
(``nmpc_rti.DaqpModel``).

Each preparation's numbers live in one float block (``PREP_FIELDS`` in order, the C code's
``prep_of``) that the preparation fills whole, so a controller's prepared QP never shares
memory with another's; the calls' other inputs and outputs pass through buffers whose
addresses are taken once (an address costs microseconds per call).
"""
from __future__ import annotations

import ctypes
import threading
from pathlib import Path
from typing import Dict, Tuple

import numpy as np

from . import codegen
from .nmpc_ocp import NP, NU, NX

FLAGS = ("-O3",)            # over codegen.FLAGS: the loops of SOURCE vectorised (measured: faster)
NOT_FINITE = -100           # the QP's flag for an H or A not finite (never given to DAQP)

SOURCE = r"""/* The RTI's numeric step in C (components/control/rti_kernel.py): the preparation of the
   condensed QP (stage loads, the linearisation by the generated rti_lin, the condensing, H,
   the gradient's constant part, bounds and rows) and the feedback (gradient and row bounds
   at the new inputs, DAQP's working set, the expansion of the QP's solution), each one call
   on memory the caller owns, in the layouts of rti_kernel.py. The arithmetic is that of the
   numpy path of components/control/nmpc_rti.py, summed in another order.

   Compiled after the source CasADi generates for rti_lin (which defines casadi_real,
   casadi_int and rti_lin). */
#include <stdlib.h>
#include <string.h>

#define NX 6
#define NU 3
#define NP 3
#define STRIDE 9            /* w = [x_0, mu_0, x_1, mu_1, ..., x_N, s, sigma] */
#define DAQP_INF 1.0e30
#define DAQP_ACTIVE 1
#define DAQP_LOWER 2

static const int SOFT_ROWS[2] = {2, 5};     /* theta, q */

typedef struct {
    int N, n_u, nc, nz, n_rows, n_sigma, soft_terminal, use_jac, n_w, n_g, i_s, i_sigma;
} Dims;

static Dims dims_of(const int *d)
{
    Dims m;
    m.N = d[0];
    m.n_sigma = d[1];
    m.soft_terminal = d[2];
    m.use_jac = d[3];
    m.n_u = NU * m.N;
    m.nc = 2 * m.n_u + NX + 1;              /* G's columns: [du, dx_0, dl, 1] */
    m.i_s = m.n_u;
    m.i_sigma = m.n_u + m.soft_terminal;
    m.nz = m.i_sigma + m.n_sigma;
    m.n_rows = 1 + 2 * m.n_sigma;
    m.n_w = STRIDE * m.N + NX + 1 + m.n_sigma;
    m.n_g = NX * (m.N + 1) + 1 + 2 * m.n_sigma;
    return m;
}

/* Offsets into the blocks (rti_kernel.py names the same fields in the same order). */
typedef struct { const double *H_const, *R_grad, *Rd0, *W, *scalars, *soft_max; } Consts;
static Consts consts_of(const Dims *m, const double *c)
{
    Consts k;
    k.H_const = c;
    k.R_grad = k.H_const + m->nz * m->nz;
    k.Rd0 = k.R_grad + m->n_u * m->n_u;
    k.W = k.Rd0 + NU;
    k.scalars = k.W + NP * m->N;            /* terminal_weight, soft_weight, terminal_radius */
    k.soft_max = k.scalars + 3;
    return k;
}

typedef struct { double *loads, *xn, *G, *H, *A, *g_const, *lb, *ub, *d_bar, *w_bar, *ref, *mu_prev; } Prep;
static Prep prep_of(const Dims *m, double *p)
{
    Prep q;
    q.loads = p;
    q.xn = q.loads + NP * m->N;
    q.G = q.xn + NX * m->N;
    q.H = q.G + (m->N + 1) * NX * m->nc;
    q.A = q.H + m->nz * m->nz;
    q.g_const = q.A + m->n_rows * m->nz;
    q.lb = q.g_const + m->nz;
    q.ub = q.lb + m->nz;
    q.d_bar = q.ub + m->nz;
    q.w_bar = q.d_bar + 2;
    q.ref = q.w_bar + m->n_w;
    q.mu_prev = q.ref + NP * m->N;
    return q;
}

/* tau_E,k + J_k (nu_k - nu_hat), nu_k the velocity of stage k's state in w (J row-major). */
static void stage_loads(const Dims *m, const double *w, const double *tau_E, const double *jac,
                        const double *nu_hat, double *loads)
{
    for (int k = 0; k < m->N; ++k)
        for (int i = 0; i < NP; ++i) {
            double l = tau_E[NP * k + i];
            if (m->use_jac)
                for (int j = 0; j < 3; ++j)
                    l += jac[9 * k + 3 * i + j] * (w[STRIDE * k + 3 + j] - nu_hat[j]);
            loads[NP * k + i] = l;
        }
}

/* row_i[j] = sum_l A_row_i[l] G_prev_l[j] over j in [from, to), for the 6 rows of a stage. */
static void stage_product(double *restrict G_next, const double *restrict A_k, const double *restrict G_prev,
                          int nc, int from, int to)
{
    for (int i = 0; i < NX; ++i) {
        const double *a = A_k + NX * i;
        const double *g0 = G_prev, *g1 = g0 + nc, *g2 = g1 + nc, *g3 = g2 + nc, *g4 = g3 + nc, *g5 = g4 + nc;
        double *restrict row = G_next + i * nc;
        for (int j = from; j < to; ++j)
            row[j] = a[0] * g0[j] + a[1] * g1[j] + a[2] * g2[j] + a[3] * g3[j] + a[4] * g4[j] + a[5] * g5[j];
    }
}

/* dx_{k+1} = A_k dx_k + B_k du_k + D_k dl_k + c_k, dx_0 = [0 I 0 0], over the columns
   [du (3 N), dx_0 (6), dl (3 N), 1]: at stage k only du_j, dl_j of j < k, dx_0 and 1 are
   nonzero, and G is zero elsewhere. A: N x 6 x 6 row-major, B, D: the generated function's
   (6, 3 N) column-major blocks, gaps: N x 6. */
static void condense(const Dims *m, const double *A, const double *B, const double *D, const double *gaps,
                     double *G)
{
    const int N = m->N, nc = m->nc, x0 = m->n_u, l0 = m->n_u + NX, one = nc - 1;
    memset(G, 0, sizeof(double) * (size_t)(N + 1) * NX * nc);
    for (int i = 0; i < NX; ++i)
        G[i * nc + x0 + i] = 1.0;
    for (int k = 0; k < N; ++k) {
        const double *Gk = G + (long)k * NX * nc;
        double *Gn = G + (long)(k + 1) * NX * nc;
        stage_product(Gn, A + 36 * k, Gk, nc, 0, NU * k);
        stage_product(Gn, A + 36 * k, Gk, nc, x0, x0 + NX + NU * k);
        stage_product(Gn, A + 36 * k, Gk, nc, one, one + 1);
        for (int i = 0; i < NX; ++i) {
            double *row = Gn + i * nc;
            row[one] += gaps[NX * k + i];
            for (int j = 0; j < NU; ++j) {
                row[NU * k + j] = B[(NU * k + j) * NX + i];
                row[l0 + NP * k + j] = D[(NP * k + j) * NX + i];
            }
        }
    }
}

/* The preparation (nmpc_rti.RtiOcp.prepare): in = [w_bar, tau_E, dtau_dnu, nu_hat, ref,
   mu_prev, lam_f]; out: the Prep block. Returns 1 when H and A are finite, 0 when not, -1
   when the work cannot be allocated or rti_lin fails. */
int rti_prepare(const int *dims, const double *consts, const double *in, double *out)
{
    const Dims m = dims_of(dims);
    const Consts c = consts_of(&m, consts);
    const Prep p = prep_of(&m, out);
    const int N = m.N, n_u = m.n_u, nz = m.nz;
    const double *w = in, *tau_E = w + m.n_w, *jac = tau_E + NP * N, *nu_hat = jac + 9 * N,
                 *ref = nu_hat + 3, *mu_prev = ref + NP * N, lam_f = mu_prev[NU];
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    rti_lin_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    /* Work of this call only: calls from several threads never share memory. */
    double *work = malloc(sizeof(double) * (size_t)(123 * N + sz_w));
    const casadi_real **arg = malloc(sizeof(casadi_real *) * (size_t)(sz_arg + 3));
    casadi_real **res = malloc(sizeof(casadi_real *) * (size_t)(sz_res + 4));
    casadi_int *iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw + 1));
    if (!work || !arg || !res || !iw) {
        free(work); free(arg); free(res); free(iw);
        return -1;
    }
    double *X = work, *U = X + NX * N, *Amap = U + NU * N, *Bmap = Amap + 36 * N, *Dmap = Bmap + 18 * N,
           *A = Dmap + 18 * N, *gaps = A + 36 * N, *lin_w = gaps + NX * N;

    memcpy(p.w_bar, w, sizeof(double) * m.n_w);
    memcpy(p.ref, ref, sizeof(double) * NP * N);
    memcpy(p.mu_prev, mu_prev, sizeof(double) * NU);
    stage_loads(&m, w, tau_E, jac, nu_hat, p.loads);
    for (int k = 0; k < N; ++k) {
        memcpy(X + NX * k, w + STRIDE * k, sizeof(double) * NX);
        memcpy(U + NU * k, w + STRIDE * k + NX, sizeof(double) * NU);
    }
    arg[0] = X; arg[1] = U; arg[2] = p.loads;
    res[0] = p.xn; res[1] = Amap; res[2] = Bmap; res[3] = Dmap;
    const int failed = rti_lin(arg, res, iw, lin_w, 0);
    free(arg); free(res); free(iw);
    if (failed) {
        free(work);
        return -1;
    }
    /* A_k row-major, with the load's dependence on the stage's velocity (D_k J_k). */
    for (int k = 0; k < N; ++k)
        for (int i = 0; i < NX; ++i) {
            for (int j = 0; j < NX; ++j)
                A[36 * k + NX * i + j] = Amap[(NX * k + j) * NX + i];
            if (m.use_jac)
                for (int j = 0; j < 3; ++j) {
                    double s = 0.0;
                    for (int l = 0; l < NP; ++l)
                        s += Dmap[(NP * k + l) * NX + i] * jac[9 * k + 3 * l + j];
                    A[36 * k + NX * i + 3 + j] += s;
                }
            gaps[NX * k + i] = p.xn[NX * k + i] - w[STRIDE * (k + 1) + i];
        }
    condense(&m, A, Bmap, Dmap, gaps, p.G);

    /* H = H_const + 2 Yu' W Yu + 2 lam_f Gn' Gn: rank-one updates by the pose rows of G's du
       columns (stage k + 1's nonzero in du_j, j <= k), the upper triangle, then mirrored. */
    double *H = p.H;
    memset(H, 0, sizeof(double) * nz * nz);
    for (int k = 0; k < N; ++k)
        for (int i = 0; i < NP; ++i) {
            const double *v = p.G + ((long)(k + 1) * NX + i) * m.nc;
            const double wk = c.W[NP * k + i];
            const int n = NU * (k + 1);
            for (int a = 0; a < n; ++a) {
                const double s = wk * v[a];
                double *restrict h = H + a * nz;
                for (int b = a; b < n; ++b)
                    h[b] += s * v[b];
            }
        }
    const double lam = lam_f > 0.0 ? lam_f : 0.0;
    for (int a = 0; a < n_u; ++a)
        for (int b = a; b < n_u; ++b) {
            const double *Gn = p.G + (long)N * NX * m.nc;
            double h = c.H_const[a * nz + b] + 2.0 * H[a * nz + b];
            h += 2.0 * lam * (Gn[a] * Gn[b] + Gn[m.nc + a] * Gn[m.nc + b]);
            H[a * nz + b] = H[b * nz + a] = h;
        }
    for (int a = n_u; a < nz; ++a)
        for (int b = 0; b < nz; ++b)
            H[a * nz + b] = H[b * nz + a] = c.H_const[a * nz + b];

    /* The gradient at zero deviations less the pose term, the bounds, the rows. */
    for (int a = 0; a < nz; ++a) {
        p.g_const[a] = 0.0;
        p.lb[a] = -DAQP_INF;
        p.ub[a] = DAQP_INF;
    }
    for (int a = 0; a < n_u; ++a) {
        double s = 0.0;
        for (int b = 0; b < n_u; ++b)
            s += c.R_grad[a * n_u + b] * U[b];
        p.g_const[a] = s;
        p.lb[a] = -1.0 - U[a];
        p.ub[a] = 1.0 - U[a];
    }
    for (int i = 0; i < NU; ++i)
        p.g_const[i] -= c.Rd0[i] * mu_prev[i];
    memset(p.A, 0, sizeof(double) * m.n_rows * nz);
    const double *XN = w + STRIDE * N;
    p.d_bar[0] = XN[0] - ref[NP * (N - 1)];
    p.d_bar[1] = XN[1] - ref[NP * (N - 1) + 1];
    const double *Gn = p.G + (long)N * NX * m.nc;
    for (int a = 0; a < n_u; ++a)
        p.A[a] = 2.0 * (p.d_bar[0] * Gn[a] + p.d_bar[1] * Gn[m.nc + a]);
    const double *s_w = w + STRIDE * N + NX;           /* s, then sigma */
    if (m.soft_terminal) {
        p.A[m.i_s] = -1.0;
        p.g_const[m.i_s] = c.scalars[0];
        p.lb[m.i_s] = -s_w[0];
    }
    const int n = m.n_sigma;
    for (int r = 0; r < n; ++r) {
        const int k = r / 2, comp = SOFT_ROWS[r % 2];
        const double *v = p.G + ((long)(k + 1) * NX + comp) * m.nc;
        double *up = p.A + (1 + r) * nz, *down = p.A + (1 + n + r) * nz;
        for (int a = 0; a < n_u; ++a) {
            up[a] = v[a];
            down[a] = -v[a];
        }
        up[m.i_sigma + r] = down[m.i_sigma + r] = -1.0;
        p.g_const[m.i_sigma + r] = c.scalars[1];
        p.lb[m.i_sigma + r] = -s_w[1 + r];
    }
    free(work);
    int finite = 1;             /* x - x is 0 for a finite x, NaN for an infinite or NaN one */
    for (long a = 0; a < (long)nz * nz; ++a)
        finite &= H[a] - H[a] == 0.0;
    for (long a = 0; a < (long)m.n_rows * nz; ++a)
        finite &= p.A[a] - p.A[a] == 0.0;
    return finite;
}

/* The feedback's QP data (nmpc_rti.RtiOcp.qp_data): in = [x_hat, loads (the stage loads at
   the new inputs), ref, mu_prev]; out = [g (nz), bupper (nz + n_rows), blower (nz + n_rows),
   aff ((N + 1) 6)]. */
void rti_feedback(const int *dims, const double *consts, const double *prep, const double *in, double *out)
{
    const Dims m = dims_of(dims);
    const Consts c = consts_of(&m, consts);
    const Prep p = prep_of(&m, (double *)prep);
    const int N = m.N, n_u = m.n_u, nz = m.nz, nc = m.nc;
    const double *x_hat = in, *loads = x_hat + NX, *ref = loads + NP * N, *mu_prev = ref + NP * N;
    double *g = out, *bu = g + nz, *bl = bu + nz + m.n_rows, *aff = bl + nz + m.n_rows;
    const double *w = p.w_bar;

    /* aff = G[:, dx_0, dl, 1] [x_hat - x_bar_0, loads - loads_bar, 1] */
    for (int k = 0; k <= N; ++k)
        for (int i = 0; i < NX; ++i) {
            const double *row = p.G + ((long)k * NX + i) * nc;
            double s = row[nc - 1];
            for (int j = 0; j < NX; ++j)
                s += row[n_u + j] * (x_hat[j] - w[j]);
            for (int j = 0; j < NP * k; ++j)      /* stage k depends on the loads of j < k */
                s += row[n_u + NX + j] * (loads[j] - p.loads[j]);
            aff[NX * k + i] = s;
        }
    /* g = g_const + 2 Yu' W e, e the pose errors at du = 0 */
    for (int a = 0; a < nz; ++a)
        g[a] = p.g_const[a];
    for (int k = 0; k < N; ++k)
        for (int i = 0; i < NP; ++i) {
            const double e = w[STRIDE * (k + 1) + i] + aff[NX * (k + 1) + i] - ref[NP * k + i];
            const double s = 2.0 * c.W[NP * k + i] * e;
            const double *v = p.G + ((long)(k + 1) * NX + i) * nc;
            for (int a = 0; a < NU * (k + 1); ++a)
                g[a] += s * v[a];
        }
    for (int i = 0; i < NU; ++i)
        g[i] -= c.Rd0[i] * (mu_prev[i] - p.mu_prev[i]);
    for (int a = 0; a < nz; ++a) {
        bu[a] = p.ub[a];
        bl[a] = p.lb[a];
    }
    for (int r = 0; r < m.n_rows; ++r)
        bl[nz + r] = -DAQP_INF;
    const double *d = p.d_bar, *s_w = w + STRIDE * N + NX, rho = c.scalars[2];
    const double s_bar = m.soft_terminal ? s_w[0] : 0.0;
    const double e0 = aff[NX * N] - (ref[NP * (N - 1)] - p.ref[NP * (N - 1)]);
    const double e1 = aff[NX * N + 1] - (ref[NP * (N - 1) + 1] - p.ref[NP * (N - 1) + 1]);
    bu[nz] = rho * rho + s_bar - (d[0] * d[0] + d[1] * d[1]) - 2.0 * (d[0] * e0 + d[1] * e1);
    const int n = m.n_sigma;
    for (int r = 0; r < n; ++r) {
        const int k = r / 2, comp = SOFT_ROWS[r % 2];
        const double x = w[STRIDE * (k + 1) + comp] + aff[NX * (k + 1) + comp];
        const double limit = c.soft_max[r % 2];
        bu[nz + 1 + r] = limit - x + s_w[1 + r];
        bu[nz + 1 + n + r] = limit + x + s_w[1 + r];
    }
}

/* DAQP's working set from NLP-layout multipliers (nmpc_rti.RtiOcp.active_set). */
void rti_active_set(const int *dims, const double *lam_x, const double *lam_g, int *sense)
{
    const Dims m = dims_of(dims);
    const int s = STRIDE * m.N + NX, g0 = NX * (m.N + 1);
    for (int a = 0; a < m.nz + m.n_rows; ++a) {
        double l;
        if (a < m.n_u)
            l = lam_x[STRIDE * (a / NU) + NX + a % NU];
        else if (a < m.nz)
            l = lam_x[s + (a - m.n_u) + (m.soft_terminal ? 0 : 1)];
        else
            l = lam_g[g0 + a - m.nz];
        sense[a] = (l != 0.0 ? DAQP_ACTIVE : 0) | (l < 0.0 ? DAQP_LOWER : 0);
    }
}

/* The new iterate and, unless lam is NULL, the NLP-layout multipliers from the QP's
   solution (nmpc_rti.RtiOcp.expand and multipliers). */
void rti_expand(const int *dims, const double *prep, const double *z, const double *lam, const double *aff,
                double *w, double *lam_x, double *lam_g)
{
    const Dims m = dims_of(dims);
    const Prep p = prep_of(&m, (double *)prep);
    const int N = m.N, n_u = m.n_u, nc = m.nc, s = STRIDE * N + NX, g0 = NX * (N + 1);
    memcpy(w, p.w_bar, sizeof(double) * m.n_w);
    for (int k = 0; k <= N; ++k)
        for (int i = 0; i < NX; ++i) {
            const double *row = p.G + ((long)k * NX + i) * nc;
            double dx = 0.0;
            for (int a = 0; a < NU * k; ++a)
                dx += row[a] * z[a];
            w[STRIDE * k + i] += aff[NX * k + i] + dx;
        }
    for (int a = 0; a < n_u; ++a)
        w[STRIDE * (a / NU) + NX + a % NU] += z[a];
    if (m.soft_terminal) {
        const double v = w[s] + z[m.i_s];
        w[s] = v > 0.0 ? v : 0.0;
    }
    for (int r = 0; r < m.n_sigma; ++r) {
        const double v = w[s + 1 + r] + z[m.i_sigma + r];
        w[s + 1 + r] = v > 0.0 ? v : 0.0;
    }
    if (!lam)
        return;
    /* The multipliers of z's bounds at their variables in w, the rows' after the shooting
       rows (whose multipliers the condensed QP does not compute: 0). */
    memset(lam_x, 0, sizeof(double) * m.n_w);
    for (int a = 0; a < n_u; ++a)
        lam_x[STRIDE * (a / NU) + NX + a % NU] = lam[a];
    if (m.soft_terminal)
        lam_x[s] = lam[m.i_s];
    for (int r = 0; r < m.n_sigma; ++r)
        lam_x[s + 1 + r] = lam[m.i_sigma + r];
    memset(lam_g, 0, sizeof(double) * m.n_g);
    for (int r = 0; r < m.n_rows; ++r)
        lam_g[g0 + r] = lam[m.nz + r];
}
"""

QP_SOURCE = r"""
/* DAQP through its C API (CasADi's build of it, whose headers and library CasADi ships):
   one workspace per controller, H and A loaded in the preparation, the gradient, bounds and
   working set in the feedback, each solve started from the working set given (the
   workspace's own from its last solve is reset: a solve never depends on the history). */
#define NX_STAGE 6
#undef NX
#undef DAQP_INF
#include "daqp/api.h"
#include "daqp/utils.h"

typedef struct {
    DAQPProblem qp;
    DAQPWorkspace work;
    int ready, n, nb, n_rows, iter_limit;
    double *data;               /* rti_feedback's output: g, bupper, blower, aff */
    int *ws;                    /* rti_qp_step's working set */
} RtiQp;

void rti_qp_free(void *handle)
{
    RtiQp *q = handle;
    if (!q)
        return;
    if (q->ready) {
        free_daqp_workspace(&q->work);
        free_daqp_ldp(&q->work);
    }
    free(q->qp.H); free(q->qp.f); free(q->qp.A); free(q->qp.bupper); free(q->qp.blower); free(q->qp.sense);
    free(q->data);
    free(q->ws);
    free(q);
}

/* A workspace for the QP of dims (nz variables with simple bounds, n_rows rows); NULL
   without memory. */
void *rti_qp_new(const int *dims, int iter_limit)
{
    const Dims m = dims_of(dims);
    const int nz = m.nz, n_rows = m.n_rows;
    RtiQp *q = calloc(1, sizeof(RtiQp));
    if (!q)
        return NULL;
    const int nb = nz + n_rows;
    q->n = nz; q->nb = nb; q->n_rows = n_rows; q->iter_limit = iter_limit;
    q->qp.n = nz; q->qp.m = nb; q->qp.ms = nz;
    q->qp.H = malloc(sizeof(double) * nz * nz);
    q->qp.f = calloc(nz, sizeof(double));
    q->qp.A = malloc(sizeof(double) * (n_rows > 0 ? n_rows : 1) * nz);
    q->qp.bupper = malloc(sizeof(double) * nb);
    q->qp.blower = malloc(sizeof(double) * nb);
    q->qp.sense = calloc(nb, sizeof(int));
    q->data = malloc(sizeof(double) * (nz + 2 * nb + NX_STAGE * (m.N + 1)));
    q->ws = calloc(nb, sizeof(int));
    if (!q->qp.H || !q->qp.f || !q->qp.A || !q->qp.bupper || !q->qp.blower || !q->qp.sense || !q->data
        || !q->ws) {
        rti_qp_free(q);
        return NULL;
    }
    for (int i = 0; i < nb; ++i) {
        q->qp.bupper[i] = 1.0e30;
        q->qp.blower[i] = -1.0e30;
    }
    return q;
}

/* H (nz x nz) and A (n_rows x nz) into the workspace and factorised: DAQP's flag (negative:
   refused, e.g. -5 for an H not positive definite; the workspace must then be freed), or
   RTI_NOT_FINITE for a non-finite entry (not given to DAQP). */
int rti_qp_load(void *handle, const double *H, const double *A)
{
    RtiQp *q = handle;
    const long nH = (long)q->n * q->n, nA = (long)q->n_rows * q->n;
    int finite = 1;
    for (long i = 0; i < nH; ++i)
        finite &= H[i] - H[i] == 0.0;
    for (long i = 0; i < nA; ++i)
        finite &= A[i] - A[i] == 0.0;
    if (!finite)
        return RTI_NOT_FINITE;
    memcpy(q->qp.H, H, sizeof(double) * nH);
    memcpy(q->qp.A, A, sizeof(double) * nA);
    if (q->ready)
        return update_ldp(UPDATE_Rinv + UPDATE_M, &q->work);
    memset(&q->work, 0, sizeof(q->work));
    const int flag = setup_daqp(&q->qp, &q->work, NULL);
    if (flag < 0)
        return flag;                /* setup_daqp freed what it allocated */
    if (q->iter_limit > 0)
        q->work.settings->iter_limit = q->iter_limit;
    q->ready = 1;
    return flag;
}

/* The QP with the loaded H and A and these f, bounds and working set: DAQP's exit flag,
   the solution x (nz), the multipliers lam (nz + n_rows) and the iterations. */
int rti_qp_solve(void *handle, const double *f, const double *bupper, const double *blower, const int *sense,
                 double *x, double *lam, int *iterations)
{
    RtiQp *q = handle;
    *iterations = 0;
    if (!q->ready)
        return RTI_NOT_FINITE;
    memcpy(q->qp.f, f, sizeof(double) * q->n);
    memcpy(q->qp.bupper, bupper, sizeof(double) * q->nb);
    memcpy(q->qp.blower, blower, sizeof(double) * q->nb);
    memcpy(q->qp.sense, sense, sizeof(int) * q->nb);
    int flag = update_ldp(UPDATE_v + UPDATE_d + UPDATE_sense, &q->work);
    if (flag < 0)
        return flag;
    reset_daqp_workspace(&q->work);
    flag = activate_constraints(&q->work);
    if (flag < 0)
        return flag;
    DAQPResult res;
    res.x = x;
    res.lam = lam;
    daqp_solve(&res, &q->work);
    *iterations = res.iter;
    return res.exitflag;
}

/* The feedback's QP (rti_feedback's data, then rti_qp_solve from the working set sense):
   out = [z (nz), lam (nz + n_rows), aff ((N + 1) 6)]; DAQP's exit flag, or RTI_NOT_FINITE
   for a solution not finite. */
int rti_qp_feedback(void *handle, const int *dims, const double *consts, const double *prep, const double *in,
                    const int *sense, double *out, int *iterations)
{
    RtiQp *q = handle;
    const Dims m = dims_of(dims);
    const int nz = m.nz, nb = m.nz + m.n_rows, n_aff = NX_STAGE * (m.N + 1);
    double *g = q->data, *bu = g + nz, *bl = bu + nb, *aff = bl + nb;
    rti_feedback(dims, consts, prep, in, q->data);
    memcpy(out + nz + nb, aff, sizeof(double) * n_aff);
    const int flag = rti_qp_solve(handle, g, bu, bl, sense, out, out + nz, iterations);
    int finite = 1;
    for (int i = 0; i < nz + nb; ++i)
        finite &= out[i] - out[i] == 0.0;
    return flag == 1 && !finite ? RTI_NOT_FINITE : flag;
}

/* The RTI's feedback in one call (nmpc_rti.RtiSolver._step): DAQP's working set from the
   NLP-layout multipliers lam = [lam_x, lam_g], the QP's data at the inputs in (as
   rti_feedback), its solve, the new iterate and its multipliers; out = [z (nz), lam
   (nz + n_rows), aff ((N + 1) 6), w (n_w), lam_x (n_w), lam_g (n_g)]. The calls and their
   order are those of the step made of the separate calls: the same numbers. DAQP's exit
   flag, or RTI_NOT_FINITE for a solution or an iterate not finite. */
int rti_qp_step(void *handle, const int *dims, const double *consts, const double *prep, const double *in,
                const double *lam, double *out, int *iterations)
{
    RtiQp *q = handle;
    const Dims m = dims_of(dims);
    const int nz = m.nz, nb = m.nz + m.n_rows, n_aff = NX_STAGE * (m.N + 1);
    rti_active_set(dims, lam, lam + m.n_w, q->ws);
    const int flag = rti_qp_feedback(handle, dims, consts, prep, in, q->ws, out, iterations);
    if (flag != 1)
        return flag;
    double *w = out + nz + nb + n_aff, *lam_x = w + m.n_w, *lam_g = lam_x + m.n_w;
    rti_expand(dims, prep, out, out + nz, out + nz + nb, w, lam_x, lam_g);
    int finite = 1;
    for (int i = 0; i < m.n_w; ++i)
        finite &= w[i] - w[i] == 0.0;
    return finite ? 1 : RTI_NOT_FINITE;
}

/* DAQP's iteration limit (0: its default) for this workspace from now on. */
void rti_qp_iter_limit(void *handle, int iter_limit)
{
    RtiQp *q = handle;
    q->iter_limit = iter_limit;
    if (q->ready && iter_limit > 0)
        q->work.settings->iter_limit = iter_limit;
}
"""

PREP_FIELDS = ("loads", "xn", "G", "H", "A", "g_const", "lb", "ub", "d_bar", "w_bar", "ref", "mu_prev")
CONST_FIELDS = ("H_const", "R_grad", "Rd0", "W", "scalars", "soft_max")


class Kernel:
    """The compiled step (module docstring) for one configuration's sizes and weights: the
    generated source of the linearisation ``lin_source`` (defining ``rti_lin``) and this
    module's ``SOURCE``, compiled into the disk cache. ``path``: the library, from which
    ``casadi.external("rti_lin", path)`` loads the linearisation for Python's own calls.
    Raises ``codegen.CodegenError`` when compiling or loading fails."""

    def __init__(self, lin_source: str, *, N: int, n_sigma: int, soft_terminal: bool,
                 consts: Dict[str, np.ndarray]):
        lib, self.qp_error = None, None
        daqp = _casadi_daqp()
        if daqp is not None:
            include, folder = daqp
            source = f"{lin_source}\n{SOURCE}\n#define RTI_NOT_FINITE {NOT_FINITE}\n{QP_SOURCE}"
            try:
                lib = self._load(source, (*FLAGS, f"-I{include}"), (f"-L{folder}", "-ldaqp", f"-Wl,-rpath,{folder}"))
            except codegen.CodegenError as e:
                self.qp_error = str(e)
        else:
            self.qp_error = "CasADi ships no DAQP headers and library here"
        self.qp_in_c = lib is not None
        if lib is None:             # the QP by the daqp package (nmpc_rti.RtiSolver)
            lib = self._load(f"{lin_source}\n{SOURCE}", FLAGS, ())
        ptr = ctypes.c_void_p
        if self.qp_in_c:
            self._qp_new, self._qp_free = lib.rti_qp_new, lib.rti_qp_free
            self._qp_load, self._qp_solve = lib.rti_qp_load, lib.rti_qp_solve
            self._qp_iter_limit, self._qp_feedback = lib.rti_qp_iter_limit, lib.rti_qp_feedback
            self._qp_feedback.argtypes, self._qp_feedback.restype = [ptr] * 8, ctypes.c_int
            self._qp_step = lib.rti_qp_step
            self._qp_step.argtypes, self._qp_step.restype = [ptr] * 8, ctypes.c_int
            self._qp_new.argtypes, self._qp_new.restype = [ptr, ctypes.c_int], ptr
            self._qp_free.argtypes, self._qp_free.restype = [ptr], None
            self._qp_load.argtypes, self._qp_load.restype = [ptr] * 3, ctypes.c_int
            self._qp_solve.argtypes, self._qp_solve.restype = [ptr] * 8, ctypes.c_int
            self._qp_iter_limit.argtypes, self._qp_iter_limit.restype = [ptr, ctypes.c_int], None
        self._prepare, self._feedback = lib.rti_prepare, lib.rti_feedback
        self._active_set, self._expand = lib.rti_active_set, lib.rti_expand
        for f, n in ((self._prepare, 4), (self._feedback, 5), (self._active_set, 4), (self._expand, 8)):
            f.argtypes, f.restype = [ptr] * n, None
        self._prepare.restype = ctypes.c_int
        self.N, self.n_sigma, self.soft_terminal = N, n_sigma, soft_terminal
        self.n_u = NU * N
        self.nz = self.n_u + int(soft_terminal) + n_sigma
        self.n_rows = 1 + 2 * n_sigma
        self.n_w = (NX + NU) * N + NX + 1 + n_sigma
        self.n_g = NX * (N + 1) + 1 + 2 * n_sigma
        self.nc = 2 * self.n_u + NX + 1
        self._no_jac, self._no_nu = np.zeros(9 * N), np.zeros(3)
        self._dims = {use: np.array([N, n_sigma, int(soft_terminal), int(use)], dtype=np.intc)
                      for use in (False, True)}
        self._dims_ptr = {use: d.ctypes.data for use, d in self._dims.items()}
        self._consts = np.concatenate([np.ravel(consts[k]) for k in CONST_FIELDS]).astype(float)
        self._consts_ptr = self._consts.ctypes.data
        shapes = {"loads": (N, NP), "xn": (N, NX), "G": (N + 1, NX, self.nc), "H": (self.nz, self.nz),
                  "A": (self.n_rows, self.nz), "g_const": (self.nz,), "lb": (self.nz,), "ub": (self.nz,),
                  "d_bar": (2,), "w_bar": (self.n_w,), "ref": (N, NP), "mu_prev": (NU,)}
        self._views = {}
        offset = 0
        for name in PREP_FIELDS:
            size = int(np.prod(shapes[name]))
            self._views[name] = (offset, offset + size, shapes[name])
            offset += size
        self.prep_size = offset
        self.H_A_offsets = (self._views["H"][0], self._views["A"][0])
        # The calls' inputs and outputs pass through these (their addresses taken once: an
        # address costs microseconds per call), one call at a time.
        nb = self.nz + self.n_rows
        self._n_prepare_in = self.n_w + 3 * N + 9 * N + 3 + 3 * N + NU + 1
        self._n_feedback_in = NX + 3 * N + 3 * N + NU
        self._n_expand_in = self.nz + nb + NX * (N + 1)
        self._n_feedback_out = self.nz + 2 * nb + NX * (N + 1)
        self._in = np.zeros(max(self._n_prepare_in, self._n_feedback_in, self._n_expand_in, self.n_w + self.n_g))
        self._out = np.zeros(max(self._n_feedback_out, 2 * self.n_w + self.n_g))
        self._sense = np.zeros(nb, dtype=np.int32)
        self._in_ptr, self._out_ptr, self._sense_ptr = (a.ctypes.data for a in (self._in, self._out, self._sense))
        self._lock = threading.Lock()

    def _load(self, source: str, flags, libs):
        self.path = codegen.library(source, "nmpc_rti_kernel", flags, libs)
        try:
            return ctypes.CDLL(str(self.path))
        except OSError as e:
            codegen.discard(self.path, str(e))
            raise codegen.CodegenError(f"cannot load {self.path}: {e}") from e

    def prepare(self, w_bar, tau_E, jac, nu_hat, ref, mu_prev, lam_f) -> Tuple[np.ndarray, int, int]:
        """(block, its address, flag) of the preparation (``PREP_FIELDS``, read by
        :meth:`view`); flag 1: H and A finite; 0: not; -1: no memory, or the linearisation
        failed. ``jac`` None: held loads."""
        use = jac is not None
        block = np.empty(self.prep_size)
        address = block.ctypes.data
        with self._lock:
            np.concatenate((w_bar, np.ravel(tau_E), np.ravel(jac) if use else self._no_jac,
                            nu_hat if use else self._no_nu, np.ravel(ref), mu_prev, (lam_f,)),
                           out=self._in[:self._n_prepare_in])
            flag = self._prepare(self._dims_ptr[use], self._consts_ptr, self._in_ptr, address)
        return block, address, int(flag)

    def view(self, block: np.ndarray, name: str) -> np.ndarray:
        """The field ``name`` (``PREP_FIELDS``) of a preparation's block, in its shape."""
        a, b, shape = self._views[name]
        return block[a:b].reshape(shape)

    def feedback(self, address: int, x_hat, loads, ref, mu_prev):
        """(g, bupper, blower, aff (N + 1, 6)) of the QP prepared in the block at ``address``
        at the new inputs (``loads``: the stage loads at them)."""
        nz, nb = self.nz, self.nz + self.n_rows
        with self._lock:
            np.concatenate((x_hat, np.ravel(loads), np.ravel(ref), mu_prev), out=self._in[:self._n_feedback_in])
            self._feedback(self._dims_ptr[False], self._consts_ptr, address, self._in_ptr, self._out_ptr)
            out = self._out[:self._n_feedback_out].copy()
        return out[:nz], out[nz:nz + nb], out[nz + nb:nz + 2 * nb], out[nz + 2 * nb:].reshape(self.N + 1, NX)

    def active_set(self, lam_x, lam_g) -> np.ndarray:
        """DAQP's working set (int32) from NLP-layout multipliers."""
        with self._lock:
            np.concatenate((lam_x, lam_g), out=self._in[:self.n_w + self.n_g])
            self._active_set(self._dims_ptr[False], self._in_ptr, self._in_ptr + 8 * self.n_w, self._sense_ptr)
            return self._sense.copy()

    def expand(self, address: int, z, lam, aff):
        """(w, lam_x, lam_g): the new iterate and the NLP-layout multipliers (None without
        ``lam``) from the QP's solution, for the block at ``address``."""
        nz, nb, n_w = self.nz, self.nz + self.n_rows, self.n_w
        with self._lock:
            if lam is None:
                np.concatenate((z, np.ravel(aff)), out=self._in[:self._n_expand_in - nb])
                self._expand(self._dims_ptr[False], address, self._in_ptr, None, self._in_ptr + 8 * nz,
                             self._out_ptr, None, None)
                return self._out[:n_w].copy(), None, None
            np.concatenate((z, lam, np.ravel(aff)), out=self._in[:self._n_expand_in])
            self._expand(self._dims_ptr[False], address, self._in_ptr, self._in_ptr + 8 * nz,
                         self._in_ptr + 8 * (nz + nb), self._out_ptr, self._out_ptr + 8 * n_w,
                         self._out_ptr + 16 * n_w)
            out = self._out[:2 * n_w + self.n_g].copy()
        return out[:n_w], out[n_w:2 * n_w], out[2 * n_w:]


def _casadi_daqp():
    """(include folder, library folder) of the DAQP CasADi ships, or None."""
    try:
        import casadi
    except ImportError:
        return None
    folder = Path(casadi.__file__).parent
    include = folder / "include"
    if (include / "daqp" / "api.h").is_file() and any(folder.glob("libdaqp.*")):
        return str(include), str(folder)
    return None


class Qp:
    """One controller's DAQP workspace in C (``QP_SOURCE``; a kernel with ``qp_in_c``), with
    the buffers its calls pass (their addresses taken once). Freed by :meth:`close` (or when
    collected)."""

    def __init__(self, kernel: Kernel, iter_limit: int = 0):
        self._kernel = kernel
        nz, nb = kernel.nz, kernel.nz + kernel.n_rows
        self.handle = kernel._qp_new(kernel._dims_ptr[False], iter_limit)
        if not self.handle:
            raise MemoryError("no memory for DAQP's workspace")
        self._nz, self._nb = nz, nb
        self._f, self._bu, self._bl = np.zeros(nz), np.zeros(nb), np.zeros(nb)
        self._sense, self._iterations = np.zeros(nb, dtype=np.intc), np.zeros(1, dtype=np.intc)
        self._in = np.zeros(kernel._n_feedback_in)
        self._out = np.zeros(nz + nb + NX * (kernel.N + 1))
        self._lam = np.zeros(kernel.n_w + kernel.n_g)
        self._step_out = np.zeros(nz + nb + NX * (kernel.N + 1) + 2 * kernel.n_w + kernel.n_g)
        self._ptrs = [a.ctypes.data for a in (self._f, self._bu, self._bl, self._sense, self._out,
                                              self._out[nz:], self._iterations, self._in, self._lam,
                                              self._step_out)]

    def load(self, prep) -> int:
        """The Prepared's H and A factorised into the workspace: DAQP's flag (negative:
        refused, the workspace to be closed) or ``NOT_FINITE``."""
        own = prep.__dict__         # the views read so far (``nmpc_rti.CompiledPrepared``)
        if prep.block is not None and all(k not in own or own[k].base is prep.block for k in ("H", "A")):
            H_ptr, A_ptr = (prep.address + 8 * a for a in self._kernel.H_A_offsets)
        else:                       # arrays put in its place
            H = np.ascontiguousarray(prep.H, dtype=float)
            A = np.ascontiguousarray(prep.A, dtype=float)
            H_ptr, A_ptr = H.ctypes.data, A.ctypes.data
        return int(self._kernel._qp_load(self.handle, H_ptr, A_ptr))

    def solve(self, f, bupper, blower, sense):
        """(x, lam, exit flag, iterations) of the QP with the loaded H and A."""
        np.copyto(self._f, f)
        np.copyto(self._bu, bupper)
        np.copyto(self._bl, blower)
        np.copyto(self._sense, sense)
        p = self._ptrs
        flag = self._kernel._qp_solve(self.handle, p[0], p[1], p[2], p[3], p[4], p[5], p[6])
        out = self._out[:self._nz + self._nb].copy()
        return out[:self._nz], out[self._nz:], int(flag), int(self._iterations[0])

    def feedback(self, prep, x_hat, loads, ref, mu_prev, sense):
        """(z, lam, exit flag, aff (N + 1, 6), iterations): the QP of the Prepared at the new
        inputs (``Kernel.feedback``) solved from the working set ``sense``."""
        k = self._kernel
        np.concatenate((x_hat, np.ravel(loads), np.ravel(ref), mu_prev), out=self._in)
        np.copyto(self._sense, sense)
        p = self._ptrs
        flag = k._qp_feedback(self.handle, k._dims_ptr[False], k._consts_ptr, prep.address, p[7], p[3], p[4], p[6])
        out = self._out.copy()
        nz, nb = self._nz, self._nb
        return out[:nz], out[nz:nz + nb], int(flag), out[nz + nb:].reshape(-1, NX), int(self._iterations[0])

    def step(self, prep, x_hat, loads, ref, mu_prev, lam_x, lam_g):
        """(z, lam, aff, w, lam_x, lam_g, iterations) of the RTI's feedback on the Prepared,
        warm-started from the multipliers lam_x, lam_g; None when the QP failed."""
        k = self._kernel
        np.concatenate((x_hat, np.ravel(loads), np.ravel(ref), mu_prev), out=self._in)
        np.concatenate((lam_x, lam_g), out=self._lam)
        p = self._ptrs
        flag = k._qp_step(self.handle, k._dims_ptr[False], k._consts_ptr, prep.address, p[7], p[8], p[9], p[6])
        if flag != 1:
            return None
        out = self._step_out.copy()
        nz, nb, n_aff, n_w = self._nz, self._nb, NX * (k.N + 1), k.n_w
        a = nz + nb + n_aff
        return (out[:nz], out[nz:nz + nb], out[nz + nb:a].reshape(-1, NX), out[a:a + n_w],
                out[a + n_w:a + 2 * n_w], out[a + 2 * n_w:], int(self._iterations[0]))

    def iter_limit(self, n: int) -> None:
        self._kernel._qp_iter_limit(self.handle, n)

    def close(self) -> None:
        if self.handle:
            self._kernel._qp_free(self.handle)
            self.handle = None

    def __del__(self):
        self.close()
