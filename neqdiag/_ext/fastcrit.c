/* Cell-level kernels of the criteria and the noise floor (fast paths of neqdiag.gradients,
 * neqdiag.criteria, neqdiag.noise and neqdiag.io.precision).
 *
 * Each kernel does, cell by cell, the IEEE operations of the numpy code it stands in for, in the
 * same order, and setup.py compiles it with -ffp-contract=off (no fused multiply-add): the results
 * are bit-identical to the numpy path (tests/test_fastcrit.py compares the bits). Logarithms and
 * exponentials are not computed here: numpy's SIMD log/exp round differently from libm's, so the
 * Python side takes them with numpy between the kernels. Every array is C-contiguous (the Python
 * side makes sure); cells are flat C-order indices of the (nx, ny, nz) grid, N of them.
 *
 * grad(ok, f, m, shape, h, periodic, out, no_stencil, first_order)
 *     The finite differences of gradients.Stencils for the validity mask ok (uint8, N cells) on
 *     the m fields f (a sequence of m arrays of N float64) into out (m x 3 x N); no_stencil and
 *     first_order (uint8, N)
 *     are set to the mask's Stencils.no_stencil and .first_order.
 * stencil_var(ok, s, m, shape, hsq, periodic, kappa, div, out)
 *     noise._apply_stencil on the masked variances s (m x N) for every axis (out m x 3 x N),
 *     times kappa where kappa != 1, over div^2 where div (N) is given.
 * var_inputs(N, unbiased, count, n_v, theta, theta_x, theta_y, theta_z, eps, ok_t, ok_u, s_t, s_u, var_eps)
 *     The masked cell variances and masks of noise._component_variances.
 * criteria(N, want, flag_bits, eps_max, c_e, unresolved, ...)
 *     criteria.evaluate and the per-cell part of compute_criteria (flags, fill of the cells with
 *     fewer than two particles), from numpy's logarithms of the entropy denominator.
 * floor_nu(N, lo, hi, ...), interp(x, xp, fp, slopes, inv_step, lo, hi), floor_finish(N, lo, hi, ...)
 *     The cell-by-cell part of noise._floor_cells, a block of cells at a time, around numpy's
 *     log and exp.
 * theta_floor(n, q, cell, n_cells, count, out) -> -1, or the first particle with a bad cell index
 *     io.precision.theta_floor: one pass over the particles.
 * one_particle(at, ok, nv, su, shape, periodic, total, n) -> -1, or the first bad cell index
 *     The face-neighbour sums of noise._one_particle_variances (noise._one_particle_sums).
 * stats_add(values, solids, threshold, cap, edges, hist, table, shift) -> counts
 *     stats.CriterionStats.add: counts and histogram in one pass over the cells.
 * flag_counts(flags, bits), below_count(values, floors, count)
 *     flags.count_flags and the below-floor count of pipeline._Accumulator.add, one pass each.
 *
 * The comment above each kernel says which numpy code it follows; the physics (equations, units)
 * is documented there, with the formula functions.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ---- buffers ---------------------------------------------------------------------------- */

typedef struct {
    Py_buffer b;
    int held;
} Buf;

#define MAXBUF 40
typedef struct {
    Buf v[MAXBUF];
    int n;
} Bufs;

static void release_all(Bufs *bs) {
    for (int i = 0; i < bs->n; i++)
        if (bs->v[i].held) PyBuffer_Release(&bs->v[i].b);
    bs->n = 0;
}

/* A C-contiguous buffer of `count` items of `itemsize` bytes (None allowed when `optional`). */
static void *get(Bufs *bs, PyObject *o, Py_ssize_t count, Py_ssize_t itemsize, int writable, int optional,
                 const char *name) {
    if (o == Py_None && optional) return NULL;
    if (o == Py_None) {
        PyErr_Format(PyExc_ValueError, "%s: an array is required", name);
        return (void *)-1;
    }
    Buf *v = &bs->v[bs->n];
    if (PyObject_GetBuffer(o, &v->b, PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return (void *)-1;
    v->held = 1;
    bs->n++;
    if (v->b.itemsize != itemsize || v->b.len != count * itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items of %zd bytes, got %zd bytes", name, count,
                     itemsize, v->b.len);
        return (void *)-1;
    }
    return v->b.buf;
}

#define BAD(p) ((void *)(p) == (void *)-1)

/* A sequence of m arrays of N float64 each into ptr[0 .. m-1] (None allowed when `optional`:
 * then ptr[0] = NULL); 0, or -1 with an exception set. */
static int get_seq(Bufs *bs, PyObject *o, Py_ssize_t m, Py_ssize_t N, int optional, const double **ptr,
                   const char *name) {
    ptr[0] = NULL;
    if (o == Py_None && optional) return 0;
    PyObject *seq = PySequence_Fast(o, name);
    if (!seq) return -1;
    if (PySequence_Fast_GET_SIZE(seq) != m) {
        Py_DECREF(seq);
        PyErr_Format(PyExc_ValueError, "%s: expected %zd arrays", name, m);
        return -1;
    }
    for (Py_ssize_t j = 0; j < m; j++) {
        const double *p = get(bs, PySequence_Fast_GET_ITEM(seq, j), N, 8, 0, 0, name);
        if (BAD(p)) {
            Py_DECREF(seq);
            return -1;
        }
        ptr[j] = p;
    }
    Py_DECREF(seq); /* the buffers held in bs keep the arrays alive */
    return 0;
}

typedef struct {
    Py_ssize_t n[3], stride[3], size;
    int periodic[3];
} Grid;

static int parse_grid(PyObject *shape, PyObject *periodic, Grid *g) {
    if (!PyArg_ParseTuple(shape, "nnn", &g->n[0], &g->n[1], &g->n[2])) return -1;
    if (!PyArg_ParseTuple(periodic, "ppp", &g->periodic[0], &g->periodic[1], &g->periodic[2])) return -1;
    for (int a = 0; a < 3; a++)
        if (g->n[a] < 1) {
            PyErr_SetString(PyExc_ValueError, "shape must be positive");
            return -1;
        }
    g->stride[2] = 1;
    g->stride[1] = g->n[2];
    g->stride[0] = g->n[1] * g->n[2];
    g->size = g->n[0] * g->stride[0];
    return 0;
}

/* ---- stencil choice (gradients._categories) ---------------------------------------------- */

enum { CENTRAL, FORWARD2, BACKWARD2, FORWARD1, BACKWARD1, NO_STENCIL };

/* Flat offsets of the neighbours i + 1, i - 1, i + 2, i - 2 of a cell at coordinate c along an
 * axis of n cells and stride s (wrapped on a periodic axis), or PY_SSIZE_T_MIN beyond a
 * non-periodic edge. */
static inline void offsets(Py_ssize_t c, Py_ssize_t n, Py_ssize_t s, int periodic, Py_ssize_t off[4]) {
    static const int ks[4] = {1, -1, 2, -2};
    for (int q = 0; q < 4; q++) {
        Py_ssize_t p = c + ks[q];
        if (p < 0 || p >= n) {
            if (!periodic) { off[q] = PY_SSIZE_T_MIN; continue; }
            p = ((p % n) + n) % n;
        }
        off[q] = (p - c) * s;
    }
}

/* offsets() of every coordinate 0 .. n - 1 (4 per coordinate), or NULL without memory */
static Py_ssize_t *offset_table(Py_ssize_t n, Py_ssize_t s, int periodic) {
    Py_ssize_t *t = malloc(4 * n * sizeof *t);
    if (t)
        for (Py_ssize_t c = 0; c < n; c++) offsets(c, n, s, periodic, t + 4 * c);
    return t;
}

/* The stencil case of cell i in gradients' order of preference (its neighbours at off). */
static inline int stencil_case(const uint8_t *ok, Py_ssize_t i, const Py_ssize_t *off) {
    if (!ok[i]) return NO_STENCIL;
    int v[4];
    for (int q = 0; q < 4; q++) v[q] = off[q] != PY_SSIZE_T_MIN && ok[i + off[q]];
    if (v[0] && v[1]) return CENTRAL;
    if (v[0] && v[2]) return FORWARD2;
    if (v[1] && v[3]) return BACKWARD2;
    if (v[0]) return FORWARD1;
    if (v[1]) return BACKWARD1;
    return NO_STENCIL;
}

#define MAX_FIELDS 16

/* ---- gradients --------------------------------------------------------------------------- */

/* One cell's derivative along an axis for the m fields (the stencil from the mask; off: the
 * offsets of its neighbours), with the flags of gradients.Stencils. */
static inline void grad_cell(const uint8_t *ok, const double *const *f, Py_ssize_t m, Py_ssize_t N, Py_ssize_t i,
                             const Py_ssize_t *off, double h, double *out, uint8_t *no_stencil,
                             uint8_t *first_order) {
    const double h2 = 2.0 * h;
    const int kind = stencil_case(ok, i, off);
    if (kind == NO_STENCIL) no_stencil[i] = 1;
    if (kind == FORWARD1 || kind == BACKWARD1) first_order[i] = 1;
    for (Py_ssize_t j = 0; j < m; j++) {
        const double *fj = f[j];
        double r;
        switch (kind) {
        case CENTRAL: r = (fj[i + off[0]] - fj[i + off[1]]) / h2; break;
        /* c0 f_i + c1 f_j1 + c2 f_j2 with the coefficients of Stencils._merge */
        case FORWARD2: r = (-3.0 * fj[i] + 4.0 * fj[i + off[0]] + -1.0 * fj[i + off[2]]) / h2; break;
        case BACKWARD2: r = (3.0 * fj[i] + -4.0 * fj[i + off[1]] + 1.0 * fj[i + off[3]]) / h2; break;
        case FORWARD1: r = (-1.0 * fj[i] + 1.0 * fj[i + off[0]]) / h; break;
        case BACKWARD1: r = (1.0 * fj[i] + -1.0 * fj[i + off[1]]) / h; break;
        default: r = NAN;
        }
        out[j * 3 * N + i] = r;
    }
}

/* The grid seen along axis a as blocks of n planes of s cells: in a block the cells of the planes
 * 1 .. n - 2 lie at [first + s, first + (n - 1) s), and there both neighbours i +- 1 are i +- s (no
 * wrap, no edge). The central difference is taken over that whole range first (one loop the
 * compiler vectorises), then the cells whose central stencil is not usable, and the two end
 * planes, are redone cell by cell. */
static int grad_axis(const Grid *g, int a, double h, const uint8_t *ok, const double *const *f, Py_ssize_t m,
                     double *out, uint8_t *no_stencil, uint8_t *first_order) {
    const Py_ssize_t N = g->size, n = g->n[a], s = g->stride[a];
    const double h2 = 2.0 * h;
    out += a * N;
    if (n == 1) { /* pseudo-2D: zero derivative, NaN at invalid cells */
        for (Py_ssize_t i = 0; i < N; i++) {
            if (!ok[i]) no_stencil[i] = 1;
            for (Py_ssize_t j = 0; j < m; j++) out[j * 3 * N + i] = ok[i] ? 0.0 : NAN;
        }
        return 0;
    }
    Py_ssize_t *table = offset_table(n, s, g->periodic[a]);
    if (!table) return -1;
    for (Py_ssize_t first = 0; first < N; first += n * s) {
        const Py_ssize_t lo = first + s, hi = first + (n - 1) * s;
        for (Py_ssize_t j = 0; j < m; j++) {
            const double *fj = f[j];
            double *oj = out + j * 3 * N;
            for (Py_ssize_t i = lo; i < hi; i++) oj[i] = (fj[i + s] - fj[i - s]) / h2;
        }
        for (Py_ssize_t i = lo; i < hi; i++)
            if (!(ok[i] & ok[i + s] & ok[i - s]))
                grad_cell(ok, f, m, N, i, table + 4 * ((i - first) / s), h, out, no_stencil, first_order);
        for (Py_ssize_t i = first; i < lo; i++) grad_cell(ok, f, m, N, i, table, h, out, no_stencil, first_order);
        for (Py_ssize_t i = hi; i < first + n * s; i++)
            grad_cell(ok, f, m, N, i, table + 4 * (n - 1), h, out, no_stencil, first_order);
    }
    free(table);
    return 0;
}

static PyObject *py_grad(PyObject *self, PyObject *args) {
    PyObject *ok_o, *f_o, *shape, *periodic, *out_o, *ns_o, *fo_o;
    Py_ssize_t m;
    double h[3];
    if (!PyArg_ParseTuple(args, "OOnO(ddd)OOOO", &ok_o, &f_o, &m, &shape, &h[0], &h[1], &h[2], &periodic, &out_o,
                          &ns_o, &fo_o))
        return NULL;
    Grid g;
    if (parse_grid(shape, periodic, &g) < 0) return NULL;
    if (m < 1 || m > MAX_FIELDS) {
        PyErr_SetString(PyExc_ValueError, "grad: 1 to 16 fields");
        return NULL;
    }
    Bufs bs = {.n = 0};
    const uint8_t *ok = get(&bs, ok_o, g.size, 1, 0, 0, "ok");
    const double *f[MAX_FIELDS];
    double *out = BAD(ok) || get_seq(&bs, f_o, m, g.size, 0, f, "f") < 0
                      ? (void *)-1 : get(&bs, out_o, m * 3 * g.size, 8, 1, 0, "out");
    uint8_t *ns = BAD(out) ? (void *)-1 : get(&bs, ns_o, g.size, 1, 1, 0, "no_stencil");
    uint8_t *fo = BAD(ns) ? (void *)-1 : get(&bs, fo_o, g.size, 1, 1, 0, "first_order");
    if (BAD(fo)) { release_all(&bs); return NULL; }
    int status = 0;
    Py_BEGIN_ALLOW_THREADS
    memset(ns, 0, g.size);
    memset(fo, 0, g.size);
    for (int a = 0; a < 3 && status == 0; a++) status = grad_axis(&g, a, h[a], ok, f, m, out, ns, fo);
    Py_END_ALLOW_THREADS
    release_all(&bs);
    if (status) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

/* ---- stencil variances (noise._apply_stencil) -------------------------------------------- */

/* Weights of s[i] and of s[i+1] + s[i-1] per case (noise._W0, _W1). */
static const double W0[5] = {0.0, 2.25, 2.25, 1.0, 1.0};
static const double W1[5] = {0.25, 4.0, 4.0, 1.0, 1.0};

/* One cell's stencil variance along an axis for the m fields (off: its neighbours' offsets; c: its
 * coordinate on the axis of n cells). */
static inline void var_cell(const uint8_t *ok, const double *s, Py_ssize_t m, Py_ssize_t N, Py_ssize_t i,
                            const Py_ssize_t *off, Py_ssize_t c, Py_ssize_t n, Py_ssize_t st, int per, double hsq,
                            double kappa, const double *div, double *out) {
    const int kind = stencil_case(ok, i, off);
    for (Py_ssize_t j = 0; j < m; j++) {
        const double *sj = s + j * N;
        /* s[i+1] + s[i-1] as noise._neighbour_sum takes it: on a non-periodic end plane the one
         * neighbour alone (no addition of a zero) */
        double ns;
        if (!per && c == 0) ns = sj[i + st];
        else if (!per && c == n - 1) ns = sj[i - st];
        else ns = sj[i + off[0]] + sj[i + off[1]];
        double r;
        if (kind == CENTRAL) r = ns * 0.25;
        else if (kind == NO_STENCIL) r = NAN;
        else {
            r = W1[kind] * ns;
            r += W0[kind] * sj[i];
            if (kind == FORWARD2) r += 0.25 * sj[i + off[2]];
            else if (kind == BACKWARD2) r += 0.25 * sj[i + off[3]];
        }
        r /= hsq;
        if (kappa != 1.0) r *= kappa;
        if (div) r /= div[i] * div[i];
        out[j * 3 * N + i] = r;
    }
}

/* Stencil variance of one axis; div (N or NULL): divide by div^2 at the end (v_t /= theta**2).
 * The planes as in grad_axis: the central case over the inner planes first, then the others. */
static int var_axis(const Grid *g, int a, double hsq, double kappa, const uint8_t *ok, const double *s,
                    const double *div, Py_ssize_t m, double *out) {
    const Py_ssize_t N = g->size, n = g->n[a], st = g->stride[a];
    const int per = g->periodic[a];
    out += a * N;
    if (n == 1) { /* no variation along the axis: 0 (times kappa, over div^2) */
        for (Py_ssize_t j = 0; j < m; j++)
            for (Py_ssize_t i = 0; i < N; i++) {
                double r = 0.0;
                if (kappa != 1.0) r *= kappa;
                if (div) r /= div[i] * div[i];
                out[j * 3 * N + i] = r;
            }
        return 0;
    }
    Py_ssize_t *table = offset_table(n, st, per);
    if (!table) return -1;
    for (Py_ssize_t first = 0; first < N; first += n * st) {
        const Py_ssize_t lo = first + st, hi = first + (n - 1) * st;
        for (Py_ssize_t j = 0; j < m; j++) {
            const double *sj = s + j * N;
            double *oj = out + j * 3 * N;
            for (Py_ssize_t i = lo; i < hi; i++) oj[i] = (sj[i + st] + sj[i - st]) * 0.25 / hsq;
            if (kappa != 1.0)
                for (Py_ssize_t i = lo; i < hi; i++) oj[i] *= kappa;
            if (div)
                for (Py_ssize_t i = lo; i < hi; i++) oj[i] /= div[i] * div[i];
        }
        for (Py_ssize_t i = lo; i < hi; i++)
            if (!(ok[i] & ok[i + st] & ok[i - st])) {
                const Py_ssize_t c = (i - first) / st;
                var_cell(ok, s, m, N, i, table + 4 * c, c, n, st, per, hsq, kappa, div, out);
            }
        for (Py_ssize_t i = first; i < lo; i++) var_cell(ok, s, m, N, i, table, 0, n, st, per, hsq, kappa, div, out);
        for (Py_ssize_t i = hi; i < first + n * st; i++)
            var_cell(ok, s, m, N, i, table + 4 * (n - 1), n - 1, n, st, per, hsq, kappa, div, out);
    }
    free(table);
    return 0;
}

static PyObject *py_stencil_var(PyObject *self, PyObject *args) {
    PyObject *ok_o, *s_o, *shape, *periodic, *div_o, *out_o;
    Py_ssize_t m;
    double hsq[3], kappa;
    if (!PyArg_ParseTuple(args, "OOnO(ddd)OdOO", &ok_o, &s_o, &m, &shape, &hsq[0], &hsq[1], &hsq[2], &periodic,
                          &kappa, &div_o, &out_o))
        return NULL;
    Grid g;
    if (parse_grid(shape, periodic, &g) < 0) return NULL;
    Bufs bs = {.n = 0};
    const uint8_t *ok = get(&bs, ok_o, g.size, 1, 0, 0, "ok");
    const double *s = BAD(ok) ? (void *)-1 : get(&bs, s_o, m * g.size, 8, 0, 0, "s");
    const double *div = BAD(s) ? (void *)-1 : get(&bs, div_o, g.size, 8, 0, 1, "div");
    double *out = BAD(div) ? (void *)-1 : get(&bs, out_o, m * 3 * g.size, 8, 1, 0, "out");
    if (BAD(out)) { release_all(&bs); return NULL; }
    int status = 0;
    Py_BEGIN_ALLOW_THREADS
    for (int a = 0; a < 3 && status == 0; a++) status = var_axis(&g, a, hsq[a], kappa, ok, s, div, m, out);
    Py_END_ALLOW_THREADS
    release_all(&bs);
    if (status) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

/* nan_to_num: NaN -> 0, +-inf -> +-largest double */
static inline double to_num(double x) {
    if (isfinite(x)) return x;
    if (isnan(x)) return 0.0;
    return x > 0 ? DBL_MAX : -DBL_MAX;
}

/* var_inputs(N, unbiased, count, n_v, theta, theta_x, theta_y, theta_z, eps, ok_t, ok_u, s_t, s_u, var_eps)
 * The masked cell variances of noise._component_variances: s_t of theta (cells with two
 * particles), s_u (3 x N) of the mean velocity (cells with one), var_eps of eps_s (every cell), and
 * the two masks (uint8). n_v: the count of the velocity averages (n_eff or count). */
static PyObject *py_var_inputs(PyObject *self, PyObject *args) {
    PyObject *o[12];
    Py_ssize_t N;
    int unbiased;
    if (!PyArg_ParseTuple(args, "npOOOOOOOOOOOO", &N, &unbiased, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7], &o[8], &o[9], &o[10], &o[11]))
        return NULL;
    static const char *names[12] = {"count", "n_v", "theta", "theta_x", "theta_y", "theta_z", "eps", "ok_t",
                                    "ok_u", "s_t", "s_u", "var_eps"};
    static const Py_ssize_t items[12] = {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 3, 1};
    Bufs bs = {.n = 0};
    void *p[12];
    for (int k = 0; k < 12; k++) {
        p[k] = get(&bs, o[k], items[k] * N, (k == 7 || k == 8) ? 1 : 8, k >= 7, 0, names[k]);
        if (BAD(p[k])) { release_all(&bs); return NULL; }
    }
    const double *cnt = p[0], *nv = p[1], *theta = p[2], *th[3] = {p[3], p[4], p[5]}, *eps = p[6];
    uint8_t *ok_t = p[7], *ok_u = p[8];
    double *s_t = p[9], *s_u = p[10], *var_eps = p[11];
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < N; i++) {
        const double c = cnt[i], v = nv[i];
        const double nm1 = v > 1 ? v - 1.0 : NAN;
        const double var_lnt = 2.0 / (3.0 * nm1); /* relative variance of theta */
        const double tf = unbiased ? 1.0 : v / nm1;
        ok_t[i] = c >= 2;
        ok_u[i] = c >= 1;
        var_eps[i] = c > 0 ? eps[i] * eps[i] / c : 0.0;
        s_t[i] = ok_t[i] ? to_num(var_lnt * (theta[i] * theta[i])) : 0.0;
        for (int k = 0; k < 3; k++) s_u[k * N + i] = ok_u[i] ? to_num(th[k][i] * tf / v) : 0.0;
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    Py_RETURN_NONE;
}

/* ---- criteria ------------------------------------------------------------------------------ */

/* Bits of `want` */
enum { W_IS = 1, W_IST = 2, W_ISV = 4, W_ISE = 8, W_KNF = 16, W_KNG = 32, W_KNV = 64, W_FLOOR = 128 };
/* Flag bits, in the order of the tuple the Python side passes (neqdiag.flags.FLAGS values) */
enum { F_EMPTY, F_SINGLE, F_ZERO_THETA, F_UNRESOLVED, F_DENSE, F_NO_STENCIL, F_LOW_ORDER, F_NONPOS_D,
       F_ZERO_VEL, F_SPEED_NOISE, F_COUNT };

#define SQRT2_6 (6.0 * 1.4142135623730951)

/* |(a, b, c)| where the sum of their squares overflowed: m sqrt((a/m)^2 + (b/m)^2 + (c/m)^2), m the largest
 * magnitude (criteria._scaled_norm, operation for operation); m itself where it is infinite. */
static double scaled_norm3(double a, double b, double c) {
    const double m = fmax(fabs(a), fmax(fabs(b), fabs(c)));
    if (isinf(m)) return m;
    const double x = a / m, y = b / m, z = c / m;
    double s = x * x;
    s += y * y;
    s += z * z;
    return m * sqrt(s);
}

static PyObject *py_criteria(PyObject *self, PyObject *args) {
    /* inputs (N): count, eps, d_p, theta, g0, logn, logt, floor|None, bad_stencil, low_order;
     * grad_theta (3N)|None, grad_u (9N)|None, grad_eps (3N)|None, u (three arrays of N)|None;
     * outputs (N): D, I_s_T, I_s_vel, I_s_e, I_s, Kn_frac, Kn_gran, Kn_vel (each |None), flags (int32) */
    PyObject *o[23], *bits_o;
    Py_ssize_t N;
    int want;
    double eps_lim, c_e, unresolved;
    if (!PyArg_ParseTuple(args, "niOdddOOOOOOOOOOOOOOOOOOOOOOO", &N, &want, &bits_o, &eps_lim, &c_e, &unresolved,
                          &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11],
                          &o[12], &o[13], &o[14], &o[15], &o[16], &o[17], &o[18], &o[19], &o[20], &o[21], &o[22]))
        return NULL;
    int bit[F_COUNT];
    if (!PyArg_ParseTuple(bits_o, "iiiiiiiiii", &bit[0], &bit[1], &bit[2], &bit[3], &bit[4], &bit[5], &bit[6],
                          &bit[7], &bit[8], &bit[9]))
        return NULL;
    Bufs bs = {.n = 0};
    static const char *names[23] = {"count", "eps", "d_p", "theta", "g0", "logn", "logt", "floor",
                                    "bad_stencil", "low_order", "grad_theta", "grad_u", "grad_eps", "u", "D",
                                    "I_s_T", "I_s_vel", "I_s_e", "I_s", "Kn_frac", "Kn_gran", "Kn_vel", "flags"};
    static const Py_ssize_t items[23] = {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 3, 9, 3, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1};
    void *p[23];
    const double *u[3]; /* the mean velocity: a sequence of three arrays */
    for (int k = 0; k < 23; k++) {
        const Py_ssize_t isz = (k == 8 || k == 9) ? 1 : (k == 22 ? 4 : 8);
        const int optional = k == 7 || (k >= 10 && k <= 21);
        if (k == 13)
            p[k] = get_seq(&bs, o[k], 3, N, 1, u, names[k]) < 0 ? (void *)-1 : NULL;
        else
            p[k] = get(&bs, o[k], items[k] * N, isz, k >= 14, optional, names[k]);
        if (BAD(p[k])) { release_all(&bs); return NULL; }
    }
    const double *count = p[0], *eps = p[1], *d_p = p[2], *theta = p[3], *g0 = p[4], *logn = p[5], *logt = p[6],
                 *floor_ = p[7], *gT = p[10], *gU = p[11], *gE = p[12];
    const uint8_t *bad = p[8], *low = p[9];
    double *D = p[14], *IsT = p[15], *IsV = p[16], *IsE = p[17], *Is = p[18], *KnF = p[19], *KnG = p[20],
           *KnV = p[21];
    int32_t *flags = p[22];
    const int any_is = want & (W_IS | W_IST | W_ISV | W_ISE);
    if ((any_is && !D) || ((want & (W_IS | W_IST)) && (!IsT || !gT)) || ((want & (W_IS | W_ISV)) && (!IsV || !gU)) ||
        ((want & (W_IS | W_ISE)) && !IsE) || ((want & W_IS) && !Is) || ((want & W_KNF) && (!KnF || !gE)) ||
        ((want & W_KNG) && (!KnG || !gT)) || ((want & W_KNV) && (!KnV || !gU || !u[0]))) {
        release_all(&bs);
        PyErr_SetString(PyExc_ValueError, "criteria: an array the selection needs is missing");
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < N; i++) {
        const double cnt = count[i], th = theta[i], e = eps[i], d = d_p[i], g = g0[i];
        const int solids = cnt > 0, several = cnt >= 2, single = solids && !several;
        int32_t fl = 0;
        if (!solids) fl |= bit[F_EMPTY];
        if (single) fl |= bit[F_SINGLE];
        if (several && th == 0) fl |= bit[F_ZERO_THETA];
        if (floor_ && several && floor_[i] > unresolved * th) fl |= bit[F_UNRESOLVED];
        if (solids && e >= eps_lim) fl |= bit[F_DENSE];
        if (bad[i] && solids) fl |= bit[F_NO_STENCIL];
        if (low[i] && solids) fl |= bit[F_LOW_ORDER];
        const double fill = single ? INFINITY : NAN;
        const int still = several && th == 0;  /* theta = 0: the criteria of theta infinite (THETA_CRITERIA) */
        /* criteria.evaluate, operation for operation */
        double Dv = 0, Dok = 0, gl2 = 0, pre = 0, r0 = 0, r1 = 0, r2 = 0;
        if (any_is) {
            Dv = 2.0 * logn[i] - 3.0 * logt[i] - 3.0;
            D[i] = Dv;
            Dok = Dv > 0 ? Dv : NAN;
            if (several && !(Dv > 0)) fl |= bit[F_NONPOS_D];
            const double r = 5.0 * d / (64.0 * e * g);
            pre = r * r;
        }
        if (want & (W_IST | W_KNG)) {
            /* |grad theta / theta|^2, divided before squaring (spec: theta -> 0 neither overflows nor
             * underflows to NaN; |grad theta|^2 / theta^2 was 0 / 0 below theta ~ 1e-154) */
            const double *gt = gT + i;
            r0 = gt[0] / th, r1 = gt[N] / th, r2 = gt[2 * N] / th;
            gl2 = r0 * r0;
            gl2 += r1 * r1;
            gl2 += r2 * r2;
        }
        double ist = 0, isv = 0, ise = 0;
        if (want & W_IST) {
            const double b = 1.0 + 2.4 * e * g;
            const double a = pre * (b * b);
            ist = a * 2.5 * M_PI * gl2 / Dok;
            IsT[i] = still ? INFINITY : several ? ist : fill;
        }
        if (want & W_ISV) {
            const double *gu = gU + i;
#define GU(r, c) gu[(3 * (r) + (c)) * N]
            const double d0 = GU(0, 0), d1 = GU(1, 1), d2 = GU(2, 2);
            const double x01 = d0 - d1, x02 = d0 - d2, x12 = d1 - d2;
            const double w1 = 0.5 * (x01 * x01 + x02 * x02 + x12 * x12);
            const double y01 = GU(0, 1) + GU(1, 0), y02 = GU(0, 2) + GU(2, 0), y12 = GU(1, 2) + GU(2, 1);
            const double w2 = y01 * y01 + y02 * y02 + y12 * y12;
            const double w = (4.0 / 3.0) * w1 + w2;
            const double b = 1.0 + 1.6 * e * g;
            const double a = pre * (b * b);
            isv = (4.0 / 9.0) * a * M_PI * w / (th * Dok);
            IsV[i] = still ? INFINITY : several ? isv : fill;
        }
        if (want & W_ISE) {
            ise = c_e / Dok;
            IsE[i] = still ? INFINITY : several ? ise : fill;
        }
        if (want & W_IS) Is[i] = still ? INFINITY : several ? ist + isv + ise : fill;
        if (want & W_KNF) {
            const double *ge = gE + i;
            double q = ge[0] * ge[0];
            q += ge[N] * ge[N];
            q += ge[2 * N] * ge[2 * N];
            const double v = d * sqrt(q) / (SQRT2_6 * g * (e * e));
            KnF[i] = several ? v : fill;
        }
        if (want & W_KNG) {
            /* the norm without the squares where they overflow (theta 1e157 times its neighbours' over a cell) */
            const double gl = isinf(gl2) ? scaled_norm3(r0, r1, r2) : sqrt(gl2);
            const double v = d * gl / (SQRT2_6 * g * e);
            KnG[i] = still ? INFINITY : several ? v : fill;
        }
        if (want & W_KNV) {
            const double *gu = gU + i;
            double q = gu[0] * gu[0];
            for (int k = 1; k < 9; k++) q += gu[k * N] * gu[k * N];
            const double gnorm = sqrt(q);
            const double ux = u[0][i], uy = u[1][i], uz = u[2][i];
            const double speed = sqrt(ux * ux + uy * uy + uz * uz);
            double kn = d * gnorm / (SQRT2_6 * g * e * speed);
            if (speed == 0 && isfinite(gnorm)) kn = INFINITY;
            KnV[i] = several ? kn : fill;
            if (solids && speed == 0) fl |= bit[F_ZERO_VEL];
            if (several && speed < 2.0 * sqrt(3.0 * th / cnt)) fl |= bit[F_SPEED_NOISE];
        }
        flags[i] = fl;
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    Py_RETURN_NONE;
}

/* ---- noise floor ----------------------------------------------------------------------------- */

/* The quadratic forms of noise._floor_cells whose quantile a criterion takes (mean, variance):
 * |grad ln theta|^2, 2 S:S, |grad eps_s|^2, |grad u|^2 and the I_s sum. */
enum { Q_T, Q_W, Q_E, Q_U, Q_I, Q_COUNT };

/* The shear-form terms (k, l, A_kl^2) of noise._SHEAR_TERMS, passed in by the Python side. */
#define MAX_TERMS 81

/* A sequence of at most `most` ints in [0, limit) into out; its length, or -1 (exception set). */
static Py_ssize_t int_list(PyObject *obj, int *out, Py_ssize_t most, int limit, const char *name) {
    PyObject *seq = PySequence_Fast(obj, name);
    if (!seq) return -1;
    const Py_ssize_t k = PySequence_Fast_GET_SIZE(seq);
    int fail = k > most;
    for (Py_ssize_t r = 0; r < k && !fail; r++) {
        const long q = PyLong_AsLong(PySequence_Fast_GET_ITEM(seq, r));
        fail = q < 0 || q >= limit;
        out[r] = (int)q;
    }
    Py_DECREF(seq);
    if (fail) {
        if (!PyErr_Occurred()) PyErr_Format(PyExc_ValueError, "%s: out of range", name);
        return -1;
    }
    return k;
}

/* floor_nu(N, lo, hi, rows, terms, v_t, v_u, v_e, mW, eps, d_p, theta, g0, logn, logt, coef, mean, var, nu1,
 *          nuc, other)
 *     -> whether a shear variance is infinite (then numpy's einsum decides: the caller redoes it).
 * For the cells lo .. hi - 1 of the N (the inputs hold all N per row, the outputs the block's
 * hi - lo cells per row, so that they stay small and in cache) the coefficients cT, cW and D (coef, 3 x N), and for the k forms listed in `rows` (a
 * sequence of Q_*) their mean and variance (k x N each, noise._diag_form and _shear_variance) and,
 * unless nu1 is None, what noise._quantile takes from them: nu1 = nu where it is positive and finite
 * and the mean positive ("plain"), else 1; nuc = nu1 clipped to [0.1, 1e7] (chi2_ppf_fast);
 * other = neither plain nor NaN (those cells go to noise._quantile_reference). */
static PyObject *py_floor_nu(PyObject *self, PyObject *args) {
    PyObject *o[16], *terms_o, *rows_o;
    Py_ssize_t N, lo, hi;
    if (!PyArg_ParseTuple(args, "nnnOOOOOOOOOOOOOOOOOO", &N, &lo, &hi, &rows_o, &terms_o, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15]))
        return NULL;
    if (lo < 0 || hi < lo || hi > N) {
        PyErr_SetString(PyExc_ValueError, "floor_nu: cells lo:hi out of range");
        return NULL;
    }
    const Py_ssize_t B = hi - lo; /* the block's temporaries hold B cells per row */
    int tk[MAX_TERMS], tl[MAX_TERMS], rows[Q_COUNT];
    double ta[MAX_TERMS];
    PyObject *seq = PySequence_Fast(terms_o, "terms must be a sequence");
    if (!seq) return NULL;
    const Py_ssize_t nt = PySequence_Fast_GET_SIZE(seq);
    int fail = nt > MAX_TERMS;
    for (Py_ssize_t t = 0; t < nt && !fail; t++)
        fail = !PyArg_ParseTuple(PySequence_Fast_GET_ITEM(seq, t), "iid", &tk[t], &tl[t], &ta[t]);
    Py_DECREF(seq);
    for (Py_ssize_t t = 0; t < nt && !fail; t++) fail = tk[t] < 0 || tk[t] > 8 || tl[t] < 0 || tl[t] > 8;
    if (fail) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "floor_nu: bad terms");
        return NULL;
    }
    const Py_ssize_t k = int_list(rows_o, rows, Q_COUNT, Q_COUNT, "floor_nu rows");
    if (k < 0) return NULL;
    static const char *names[16] = {"v_t", "v_u", "v_e", "mW", "eps", "d_p", "theta", "g0", "logn", "logt",
                                    "coef", "mean", "var", "nu1", "nuc", "other"};
    static const Py_ssize_t items[10] = {3, 9, 3, 1, 1, 1, 1, 1, 1, 1};
    Bufs bs = {.n = 0};
    void *p[16];
    for (int q = 0; q < 16; q++) {
        const Py_ssize_t count = q < 10 ? items[q] * N : (q == 10 ? 3 : k) * B;
        p[q] = get(&bs, o[q], count, q == 15 ? 1 : 8, q >= 10, q >= 13, names[q]);
        if (BAD(p[q])) { release_all(&bs); return NULL; }
    }
    const double *vt = p[0], *vu = p[1], *ve = p[2], *mWa = p[3], *eps = p[4], *d_p = p[5], *theta = p[6],
                 *g0 = p[7], *logn = p[8], *logt = p[9];
    double *coef = p[10], *mean = p[11], *var = p[12], *nu1 = p[13], *nuc = p[14];
    uint8_t *other = p[15];
    if (nu1 && (!nuc || !other)) {
        release_all(&bs);
        PyErr_SetString(PyExc_ValueError, "floor_nu: nu1, nuc and other go together");
        return NULL;
    }
    int need[Q_COUNT] = {0};
    for (Py_ssize_t r = 0; r < k; r++) need[rows[r]] = 1;
    const int shear = need[Q_W] || need[Q_I];
    int inf_w = 0;
    Py_BEGIN_ALLOW_THREADS
    /* Chunks of CHUNK cells, each sum over components or terms taken for the whole chunk at once
     * (component by component, in the numpy path's order per cell): the additions of one cell
     * then do not wait on each other, and the loops over the chunk vectorise. */
    enum { CHUNK = 256 };
    double m[Q_COUNT][CHUNK], v[Q_COUNT][CHUNK], acc[CHUNK];
    for (Py_ssize_t c0 = lo; c0 < hi; c0 += CHUNK) {
        const Py_ssize_t nc = hi - c0 < CHUNK ? hi - c0 : CHUNK;
        /* _diag_form: the mean summed over the components one after the other (np.sum along
         * the first axis), the variance 2 sum v_k^2 likewise */
        const double *t0 = vt + c0, *t1 = vt + N + c0, *t2 = vt + 2 * N + c0;
        for (Py_ssize_t j = 0; j < nc; j++) {
            m[Q_T][j] = t0[j] + t1[j];
            m[Q_T][j] += t2[j];
            v[Q_T][j] = t0[j] * t0[j];
            v[Q_T][j] += t1[j] * t1[j];
            v[Q_T][j] += t2[j] * t2[j];
            v[Q_T][j] *= 2.0;
        }
        if (shear) { /* _shear_variance, term by term */
            for (Py_ssize_t j = 0; j < nc; j++) acc[j] = 0.0;
            for (Py_ssize_t t = 0; t < nt; t++) {
                const double *vk = vu + tk[t] * N + c0, *vl = vu + tl[t] * N + c0, a2 = ta[t];
                if (a2 == 1.0)
                    for (Py_ssize_t j = 0; j < nc; j++) acc[j] += vk[j] * vl[j];
                else
                    for (Py_ssize_t j = 0; j < nc; j++) acc[j] += vk[j] * a2 * vl[j];
            }
            for (Py_ssize_t j = 0; j < nc; j++) {
                if (isinf(acc[j])) inf_w = 1;
                m[Q_W][j] = mWa[c0 + j];
                v[Q_W][j] = 2.0 * acc[j];
            }
        }
        if (need[Q_E]) {
            const double *e0 = ve + c0, *e1 = ve + N + c0, *e2 = ve + 2 * N + c0;
            for (Py_ssize_t j = 0; j < nc; j++) {
                m[Q_E][j] = e0[j] + e1[j];
                m[Q_E][j] += e2[j];
                double q = e0[j] * e0[j];
                q += e1[j] * e1[j];
                q += e2[j] * e2[j];
                v[Q_E][j] = 2.0 * q;
            }
        }
        if (need[Q_U]) {
            for (Py_ssize_t j = 0; j < nc; j++) {
                m[Q_U][j] = vu[c0 + j];
                v[Q_U][j] = vu[c0 + j] * vu[c0 + j];
            }
            for (int c = 1; c < 9; c++) {
                const double *uc = vu + c * N + c0;
                for (Py_ssize_t j = 0; j < nc; j++) {
                    m[Q_U][j] += uc[j];
                    v[Q_U][j] += uc[j] * uc[j];
                }
            }
            for (Py_ssize_t j = 0; j < nc; j++) v[Q_U][j] *= 2.0;
        }
        for (Py_ssize_t j = 0; j < nc; j++) {
            const Py_ssize_t i = c0 + j, b = i - lo; /* b: the index in the block */
            double Dv = 2.0 * logn[i] - 3.0 * logt[i] - 3.0; /* entropy_denominator */
            Dv = Dv > 0 ? Dv : NAN;
            const double e = eps[i], g = g0[i], th = theta[i];
            const double r0 = 5.0 * d_p[i] / (64.0 * e * g);
            const double pre = r0 * r0;
            const double bT = 1.0 + 2.4 * e * g, bW = 1.0 + 1.6 * e * g;
            const double cT = pre * (bT * bT) * 2.5 * M_PI * 1.0 / Dv;                  /* entropy_thermal */
            const double cW = (4.0 / 9.0) * (pre * (bW * bW)) * M_PI * 1.0 / (th * Dv); /* entropy_velocity */
            coef[b] = cT;
            coef[B + b] = cW;
            coef[2 * B + b] = Dv;
            if (need[Q_I]) {
                m[Q_I][j] = cT * m[Q_T][j] + cW * m[Q_W][j];
                v[Q_I][j] = (cT * cT) * v[Q_T][j] + (cW * cW) * v[Q_W][j];
            }
        }
        for (Py_ssize_t r = 0; r < k; r++) {
            const double *mr = m[rows[r]], *vr = v[rows[r]];
            double *mo = mean + r * B + (c0 - lo), *vo = var + r * B + (c0 - lo);
            for (Py_ssize_t j = 0; j < nc; j++) {
                mo[j] = mr[j];
                vo[j] = vr[j];
            }
            if (!nu1) continue;
            double *n1 = nu1 + r * B + (c0 - lo), *nc_ = nuc + r * B + (c0 - lo);
            uint8_t *ot = other + r * B + (c0 - lo);
            for (Py_ssize_t j = 0; j < nc; j++) { /* noise._quantile */
                double nu = mr[j] * mr[j];
                nu *= 2.0;
                nu /= vr[j];
                const int plain = mr[j] > 0 && nu > 0 && nu < INFINITY;
                const double x = plain ? nu : 1.0;
                n1[j] = x;
                nc_[j] = x < 0.1 ? 0.1 : (x > 1e7 ? 1e7 : x); /* np.clip; x is never NaN */
                ot[j] = !plain && mr[j] == mr[j];
            }
        }
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    return PyBool_FromLong(inf_w);
}

/* noise._interp_uniform on x (in place: x becomes the interpolated value), after the clip of
 * chi2_ppf_fast to [xp[0], xp[-1]]. */
static PyObject *py_interp(PyObject *self, PyObject *args) {
    PyObject *x_o, *xp_o, *fp_o, *sl_o;
    double inv_step, lo, hi;
    if (!PyArg_ParseTuple(args, "OOOOddd", &x_o, &xp_o, &fp_o, &sl_o, &inv_step, &lo, &hi)) return NULL;
    Bufs bs = {.n = 0};
    Py_buffer probe;
    if (PyObject_GetBuffer(x_o, &probe, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0) return NULL;
    const Py_ssize_t N = probe.len / 8;
    PyBuffer_Release(&probe);
    if (PyObject_GetBuffer(xp_o, &probe, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    const Py_ssize_t L = probe.len / 8;
    PyBuffer_Release(&probe);
    double *x = get(&bs, x_o, N, 8, 1, 0, "x");
    const double *xp = BAD(x) ? (void *)-1 : get(&bs, xp_o, L, 8, 0, 0, "xp");
    const double *fp = BAD(xp) ? (void *)-1 : get(&bs, fp_o, L, 8, 0, 0, "fp");
    const double *sl = BAD(fp) ? (void *)-1 : get(&bs, sl_o, L, 8, 0, 0, "slopes");
    if (BAD(sl)) { release_all(&bs); return NULL; }
    if (L < 2) { release_all(&bs); PyErr_SetString(PyExc_ValueError, "interp: two nodes at least"); return NULL; }
    Py_BEGIN_ALLOW_THREADS
    const double x0 = xp[0], last = (double)(L - 2);
    for (Py_ssize_t i = 0; i < N; i++) {
        double xi = x[i];
        xi = xi < lo ? lo : (xi > hi ? hi : xi); /* np.clip: NaN stays NaN */
        double t = (xi - x0) * inv_step;
        t = t > 0.0 ? t : 0.0; /* np.fmax(t, 0): NaN -> 0 */
        t = t < last ? t : last;
        const double node = (double)(int64_t)t; /* floor, as t >= 0 */
        t -= node;
        Py_ssize_t j = (Py_ssize_t)node;
        if (t < 1e-6 || t > 1.0 - 1e-6) {
            j -= xi < xp[j];
            j += xi >= xp[j + 1];
        }
        double r = sl[j];
        r *= xi - xp[j];
        r += fp[j];
        x[i] = r;
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    Py_RETURN_NONE;
}

/* floor_finish(N, lo, hi, want, has_u, c_e, rows, x, nuc, nu1, mean, other, coef, count, eps, d_p, theta, g0,
 *              u, I_s, I_s_T, I_s_vel, Kn_frac, Kn_gran, Kn_vel, floors, below)
 * For the cells lo .. hi - 1 (x .. coef: floor_nu's block, the rest all N cells per row; u: three
 * arrays or None, without velocities), the floors
 * of noise._floor_cells for the criteria in `want` (bits in the order of
 * noise.FLOOR_CRITERIA; floors holds one row per wanted criterion, in that order). The quantile
 * of each form in `rows` (floor_nu's rows) is noise._quantile's (x nuc) (mean / nu1), x being
 * exp of the interpolated log chi-square quantile, or x itself where `other` (the reference's
 * value, put there by the caller); with x None the quantile is the mean (quantile=None).
 * With `below` (one uint8 row per wanted criterion), floor_fields' masking as well: the floor
 * NaN where fewer than two particles, below where the criterion's finite value does not exceed
 * the floor. */
static PyObject *py_floor_finish(PyObject *self, PyObject *args) {
    PyObject *o[20], *rows_o;
    Py_ssize_t N, lo, hi;
    int want, has_u;
    double c_e;
    if (!PyArg_ParseTuple(args, "nnnipdOOOOOOOOOOOOOOOOOOOOO", &N, &lo, &hi, &want, &has_u, &c_e, &rows_o, &o[0],
                          &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13],
                          &o[14], &o[15], &o[16], &o[17], &o[18], &o[19]))
        return NULL;
    if (lo < 0 || hi < lo || hi > N) {
        PyErr_SetString(PyExc_ValueError, "floor_finish: cells lo:hi out of range");
        return NULL;
    }
    const Py_ssize_t B = hi - lo; /* cells per row of floor_nu's block */
    int rows[Q_COUNT], row_of[Q_COUNT] = {-1, -1, -1, -1, -1};
    const Py_ssize_t k = int_list(rows_o, rows, Q_COUNT, Q_COUNT, "floor_finish rows");
    if (k < 0) return NULL;
    for (Py_ssize_t r = 0; r < k; r++) row_of[rows[r]] = (int)r;
    int nwant = 0;
    for (int c = 0; c < 6; c++) nwant += want >> c & 1;
    static const char *names[20] = {"x", "nuc", "nu1", "mean", "other", "coef", "count", "eps", "d_p", "theta",
                                    "g0", "u", "I_s", "I_s_T", "I_s_vel", "Kn_frac", "Kn_gran", "Kn_vel",
                                    "floors", "below"};
    Bufs bs = {.n = 0};
    void *p[20];
    const double *u[3];
    for (int q = 0; q < 20; q++) {
        const Py_ssize_t count = q <= 5 ? (q == 5 ? 3 : k) * B : (q == 11 ? 3 : (q >= 18 ? nwant : 1)) * N;
        const int optional = q <= 2 || q == 4 || q == 11 || (q >= 12 && q <= 17) || q == 19;
        if (q == 11) /* the mean velocity: a sequence of three arrays */
            p[q] = get_seq(&bs, o[q], 3, N, 1, u, names[q]) < 0 ? (void *)-1 : NULL;
        else
            p[q] = get(&bs, o[q], count, (q == 4 || q == 19) ? 1 : 8, q >= 18, optional, names[q]);
        if (BAD(p[q])) { release_all(&bs); return NULL; }
    }
    const double *x = p[0], *nuc = p[1], *nu1 = p[2], *mean = p[3], *coef = p[5], *count = p[6], *eps = p[7],
                 *d_p = p[8], *theta = p[9], *g0 = p[10];
    const uint8_t *other = p[4];
    const double *crit[6] = {p[12], p[13], p[14], p[15], p[16], p[17]};
    double *floors = p[18];
    uint8_t *below = p[19];
    /* the form each criterion of noise.FLOOR_CRITERIA (I_s, I_s_T, I_s_vel, Kn_frac, Kn_gran, Kn_vel)
     * takes the quantile of */
    static const int form[6] = {Q_I, Q_T, Q_W, Q_E, Q_T, Q_U};
    int fail = x && (!nuc || !nu1 || !other);
    for (int c = 0; c < 6; c++)
        if (want >> c & 1) fail |= row_of[form[c]] < 0 || (below && !crit[c]);
    fail |= (want & 32) && has_u && !u[0];
    if (fail) {
        release_all(&bs);
        PyErr_SetString(PyExc_ValueError, "floor_finish: an input the selection needs is missing");
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = lo; i < hi; i++) {
        const Py_ssize_t b = i - lo;
        double pick[Q_COUNT] = {0};
        for (Py_ssize_t r = 0; r < k; r++) { /* noise._quantile's value, or the mean */
            const Py_ssize_t at = r * B + b;
            double q = mean[at];
            if (x) {
                q = x[at];
                if (!other[at]) {
                    q *= nuc[at];
                    q *= mean[at] / nu1[at];
                }
            }
            pick[rows[r]] = q;
        }
        const double cT = coef[b], cW = coef[B + b], Dv = coef[2 * B + b];
        const double e = eps[i], d = d_p[i], g = g0[i], th = theta[i];
        const int several = count[i] >= 2;
        Py_ssize_t slot = 0;
        for (int c = 0; c < 6; c++) {
            if (!(want >> c & 1)) continue;
            const double qf = pick[form[c]];
            double f;
            switch (c) {
            case 0: f = c_e / Dv + qf; break; /* entropy_inelastic + the quantile of I_s_T + I_s_vel */
            case 1: f = cT * qf; break;
            case 2: f = cW * qf; break;
            case 3: f = d * sqrt(qf) / (SQRT2_6 * g * (e * e)); break;     /* knudsen_frac */
            case 4: f = d * (th * sqrt(qf)) / (SQRT2_6 * g * e * th); break; /* knudsen_gran */
            default: {                                                       /* knudsen_vel */
                double speed = NAN;
                if (has_u) {
                    const double ux = u[0][i], uy = u[1][i], uz = u[2][i];
                    speed = sqrt(ux * ux + uy * uy + uz * uz);
                }
                f = d * sqrt(qf) / (SQRT2_6 * g * e * speed);
            }
            }
            const Py_ssize_t at = slot++ * N + i;
            if (below) {
                below[at] = several && isfinite(crit[c][i]) && isfinite(f) && crit[c][i] <= f;
                floors[at] = several ? f : NAN;
            } else
                floors[at] = f;
        }
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    Py_RETURN_NONE;
}

/* ---- precision floor ------------------------------------------------------------------------- */

static PyObject *py_theta_floor(PyObject *self, PyObject *args) {
    PyObject *q_o, *cell_o, *out_o, *cnt_o;
    Py_ssize_t n, ncell;
    if (!PyArg_ParseTuple(args, "nOOnOO", &n, &q_o, &cell_o, &ncell, &cnt_o, &out_o)) return NULL;
    Bufs bs = {.n = 0};
    const double *q = get(&bs, q_o, 3 * n, 8, 0, 0, "quantum");
    const int64_t *cell = BAD(q) ? (void *)-1 : get(&bs, cell_o, n, 8, 0, 0, "cell");
    int64_t *cnt = BAD(cell) ? (void *)-1 : get(&bs, cnt_o, ncell, 8, 1, 0, "count");
    double *out = BAD(cnt) ? (void *)-1 : get(&bs, out_o, ncell, 8, 1, 0, "out");
    if (BAD(out)) { release_all(&bs); return NULL; }
    Py_ssize_t bad = -1;
    Py_BEGIN_ALLOW_THREADS
    memset(cnt, 0, ncell * sizeof *cnt);
    for (Py_ssize_t c = 0; c < ncell; c++) out[c] = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        const int64_t c = cell[i];
        if (c < 0 || c >= ncell) { bad = i; break; }
        const double *qi = q + 3 * i;
        double q2 = qi[0] * qi[0];
        q2 += qi[1] * qi[1];
        q2 += qi[2] * qi[2];
        q2 /= 36.0;
        cnt[c] += 1;
        out[c] += q2;
    }
    if (bad < 0)
        for (Py_ssize_t c = 0; c < ncell; c++) out[c] = cnt[c] > 0 ? out[c] / (double)cnt[c] : NAN;
    Py_END_ALLOW_THREADS
    release_all(&bs);
    return PyLong_FromSsize_t(bad);
}


/* ---- statistics ----------------------------------------------------------------------------- */

/* stats_add(values, solids, threshold, cap, edges, hist, table, shift) -> (valid, between, capped, nonfinite, undefined,
 *           solid, below)
 * stats.CriterionStats.add in one pass over the cells: of the cells with solids (uint8 solids != 0),
 * the counts of stats._counts; each value capped as the PDF takes it (non-finite or >= cap: the cap)
 * is added to hist (int64, one per bin) as np.histogram(values, bins=edges) bins it: bin i holds
 * edges[i] <= v < edges[i + 1], the last bin its right edge too, values outside the edges none;
 * `below` counts the capped values under edges[0]. The edges must increase strictly (the caller
 * checks).
 * The bin is found without a search where edges[0] > 0: the bits of a positive double, read as an
 * integer, grow with its value, so (bits >> shift) - (bits of edges[0] >> shift) numbers buckets of
 * values in order, and table[bucket] (int32) is the bin of the bucket's smallest value >= edges[0]
 * (made by the caller); the bin of x is that one or, past the edges inside its bucket, a later one.
 * table None: a binary search. */
static inline uint64_t bits_of(double x) {
    uint64_t u;
    memcpy(&u, &x, 8);
    return u;
}

static PyObject *py_stats_add(PyObject *self, PyObject *args) {
    PyObject *v_o, *s_o, *e_o, *h_o, *t_o;
    double thr, cap;
    int shift;
    if (!PyArg_ParseTuple(args, "OOddOOOi", &v_o, &s_o, &thr, &cap, &e_o, &h_o, &t_o, &shift)) return NULL;
    Bufs bs = {.n = 0};
    Py_buffer vb, eb, tb;
    if (PyObject_GetBuffer(v_o, &vb, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    const Py_ssize_t n = vb.len / 8;
    PyBuffer_Release(&vb);
    if (PyObject_GetBuffer(e_o, &eb, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    const Py_ssize_t ne = eb.len / 8;
    PyBuffer_Release(&eb);
    Py_ssize_t nt = 0;
    if (t_o != Py_None) {
        if (PyObject_GetBuffer(t_o, &tb, PyBUF_C_CONTIGUOUS) < 0) return NULL;
        nt = tb.len / 4;
        PyBuffer_Release(&tb);
    }
    if (ne < 2 || shift < 0 || shift > 52) {
        PyErr_SetString(PyExc_ValueError, "stats_add: at least two edges and a shift of 0 to 52 are needed");
        return NULL;
    }
    const double *v = get(&bs, v_o, n, 8, 0, 0, "values");
    const uint8_t *sol = BAD(v) ? (void *)-1 : get(&bs, s_o, n, 1, 0, 0, "solids");
    const double *e = BAD(sol) ? (void *)-1 : get(&bs, e_o, ne, 8, 0, 0, "edges");
    int64_t *hist = BAD(e) ? (void *)-1 : get(&bs, h_o, ne - 1, 8, 1, 0, "hist");
    const int32_t *table = BAD(hist) ? (void *)-1 : get(&bs, t_o, nt, 4, 0, 1, "table");
    if (BAD(table)) { release_all(&bs); return NULL; }
    const Py_ssize_t nb = ne - 1;
    const double lo = e[0], hi = e[nb];
    if (table && !(lo > 0 && nt == (Py_ssize_t)((bits_of(hi) >> shift) - (bits_of(lo) >> shift)) + 1)) {
        release_all(&bs);
        PyErr_SetString(PyExc_ValueError, "stats_add: the table does not fit the edges");
        return NULL;
    }
    for (Py_ssize_t t = 0; t < nt; t++)
        if (table[t] < 0 || table[t] >= nb) {
            release_all(&bs);
            PyErr_SetString(PyExc_ValueError, "stats_add: a table entry is not a bin");
            return NULL;
        }
    long long valid = 0, between = 0, capped = 0, nonfinite = 0, undefined = 0, solid = 0, below = 0;
    Py_BEGIN_ALLOW_THREADS
    const uint64_t b0 = table ? bits_of(lo) >> shift : 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!sol[i]) continue;
        solid++;
        double x = v[i];
        /* without branches: the categories of neighbouring cells follow no pattern */
        const int fin = isfinite(x) != 0, ok = fin & (x <= thr), mid = fin & (x > thr) & (x < cap);
        valid += ok;
        between += mid;
        nonfinite += !fin;
        undefined += x != x; /* NaN: the part of nonfinite that is undefined, not infinite */
        capped += !(ok | mid);
        x = fin && x < cap ? x : cap; /* np.minimum(v, cap), the cap where not finite */
        if (x < lo) { below++; continue; }
        if (!(x <= hi)) continue;
        Py_ssize_t a;
        if (table) { /* lo <= x <= hi, lo > 0: x's bucket is inside the table */
            a = table[(bits_of(x) >> shift) - b0];
            while (a < nb - 1 && x >= e[a + 1]) a++;
        } else { /* the last of e[0 .. nb - 1] that is <= x */
            const double *base = e;
            Py_ssize_t len = nb;
            while (len > 1) {
                const Py_ssize_t half = len >> 1;
                base = base[half] <= x ? base + half : base;
                len -= half;
            }
            a = base - e;
        }
        hist[a]++;
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    return Py_BuildValue("LLLLLLL", valid, between, capped, nonfinite, undefined, solid, below);
}

/* flag_counts(flags, bits) -> tuple: flags.count_flags, for int32 flags: how many cells carry each of
 * the bits (bit numbers 0 .. 31), in one pass. */
static PyObject *py_flag_counts(PyObject *self, PyObject *args) {
    PyObject *f_o, *b_o;
    if (!PyArg_ParseTuple(args, "OO", &f_o, &b_o)) return NULL;
    Py_buffer fb;
    if (PyObject_GetBuffer(f_o, &fb, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    const Py_ssize_t n = fb.len / 4;
    PyBuffer_Release(&fb);
    int bits[32];
    const Py_ssize_t nbits = int_list(b_o, bits, 32, 32, "flag_counts bits");
    if (nbits < 0) return NULL;
    Bufs bs = {.n = 0};
    const int32_t *f = get(&bs, f_o, n, 4, 0, 0, "flags");
    if (BAD(f)) { release_all(&bs); return NULL; }
    long long per[32] = {0};
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < nbits; k++) { /* one pass per bit over a grid in cache: vectorized */
        const int j = bits[k];
        long long c = 0;
        for (Py_ssize_t i = 0; i < n; i++) c += ((uint32_t)f[i] >> j) & 1u;
        per[k] = c;
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    PyObject *out = PyTuple_New(nbits);
    for (Py_ssize_t k = 0; out && k < nbits; k++) {
        PyObject *c = PyLong_FromLongLong(per[k]);
        if (!c) { Py_DECREF(out); return NULL; }
        PyTuple_SET_ITEM(out, k, c);
    }
    return out;
}

/* below_count(values, floors, count) -> int: the cells with two or more particles whose finite value
 * does not exceed its finite floor (pipeline._Accumulator.add's count of cells below the noise floor). */
static PyObject *py_below_count(PyObject *self, PyObject *args) {
    PyObject *v_o, *f_o, *c_o;
    if (!PyArg_ParseTuple(args, "OOO", &v_o, &f_o, &c_o)) return NULL;
    Py_buffer vb;
    if (PyObject_GetBuffer(v_o, &vb, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    const Py_ssize_t n = vb.len / 8;
    PyBuffer_Release(&vb);
    Bufs bs = {.n = 0};
    const double *v = get(&bs, v_o, n, 8, 0, 0, "values");
    const double *fl = BAD(v) ? (void *)-1 : get(&bs, f_o, n, 8, 0, 0, "floors");
    const double *cnt = BAD(fl) ? (void *)-1 : get(&bs, c_o, n, 8, 0, 0, "count");
    if (BAD(cnt)) { release_all(&bs); return NULL; }
    long long below = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++)
        below += (cnt[i] >= 2) & (isfinite(v[i]) != 0) & (isfinite(fl[i]) != 0) & (v[i] <= fl[i]);
    Py_END_ALLOW_THREADS
    release_all(&bs);
    return PyLong_FromLongLong(below);
}

/* one_particle(at, ok, nv, su, shape, periodic, total, n): the neighbour sums of
 * noise._one_particle_variances, in its order. For each cell at[i] (a flat index into `shape`, its
 * last three axes the grid's) and each grid axis longer than one, its two face neighbours (wrapped
 * where periodic, else only inside the grid): total[c][i] += su[c][nb] * (nv[nb] * w) for c = 0..2
 * and n[i] += w, where w = 1 if ok[nb] and nv[nb] > 1, else 0 (a neighbour with w = 0 still adds
 * su * 0, as numpy does: a NaN there stays NaN). Returns -1, or the i of an index outside `shape`. */
static PyObject *py_one_particle(PyObject *self, PyObject *args) {
    PyObject *at_o, *ok_o, *nv_o, *su_o, *shape_o, *per_o, *tot_o, *n_o;
    if (!PyArg_ParseTuple(args, "OOOOOOOO", &at_o, &ok_o, &nv_o, &su_o, &shape_o, &per_o, &tot_o, &n_o)) return NULL;
    Py_ssize_t shape[8], ndim, size = 1, m;
    int per[3];
    PyObject *sh = PySequence_Fast(shape_o, "shape: a sequence");
    if (!sh) return NULL;
    ndim = PySequence_Fast_GET_SIZE(sh);
    if (ndim < 3 || ndim > 8) { Py_DECREF(sh); PyErr_SetString(PyExc_ValueError, "shape: 3 to 8 axes"); return NULL; }
    for (Py_ssize_t a = 0; a < ndim; a++) {
        shape[a] = PyLong_AsSsize_t(PySequence_Fast_GET_ITEM(sh, a));
        if (shape[a] < 1 || shape[a] > PY_SSIZE_T_MAX / size) {
            Py_DECREF(sh);
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "shape: positive lengths, a product that fits");
            return NULL;
        }
        size *= shape[a];
    }
    Py_DECREF(sh);
    PyObject *pe = PySequence_Fast(per_o, "periodic: a sequence");
    if (!pe) return NULL;
    if (PySequence_Fast_GET_SIZE(pe) != 3) { Py_DECREF(pe); PyErr_SetString(PyExc_ValueError, "periodic: 3 flags"); return NULL; }
    for (int j = 0; j < 3; j++) {
        const int t = PyObject_IsTrue(PySequence_Fast_GET_ITEM(pe, j));
        if (t < 0) { Py_DECREF(pe); return NULL; }
        per[j] = t;
    }
    Py_DECREF(pe);
    Py_buffer ab;
    if (PyObject_GetBuffer(at_o, &ab, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    m = ab.len / 8;
    PyBuffer_Release(&ab);
    Bufs bs = {.n = 0};
    const int64_t *at = get(&bs, at_o, m, 8, 0, 0, "at");
    const uint8_t *ok = BAD(at) ? (void *)-1 : get(&bs, ok_o, size, 1, 0, 0, "ok");
    const double *nv = BAD(ok) ? (void *)-1 : get(&bs, nv_o, size, 8, 0, 0, "nv");
    const double *su = BAD(nv) ? (void *)-1 : get(&bs, su_o, 3 * size, 8, 0, 0, "su");
    double *tot = BAD(su) ? (void *)-1 : get(&bs, tot_o, 3 * m, 8, 1, 0, "total");
    double *n = BAD(tot) ? (void *)-1 : get(&bs, n_o, m, 8, 1, 0, "n");
    if (BAD(n)) { release_all(&bs); return NULL; }
    Py_ssize_t bad = -1;
    const Py_ssize_t off = ndim - 3;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m; i++) { tot[i] = tot[m + i] = tot[2 * m + i] = 0.0; n[i] = 0.0; }
    for (Py_ssize_t i = 0; i < m && bad < 0; i++)
        if (at[i] < 0 || at[i] >= size) bad = i;
    for (int j = 0; j < 3 && bad < 0; j++) {
        const Py_ssize_t a = off + j, len = shape[a];
        if (len == 1) continue;
        Py_ssize_t stride = 1;
        for (Py_ssize_t b = a + 1; b < ndim; b++) stride *= shape[b];
        for (int step = -1; step <= 1; step += 2)
            for (Py_ssize_t i = 0; i < m; i++) {
                const Py_ssize_t coord = at[i] / stride % len;
                Py_ssize_t k = coord + step;
                if (k < 0 || k >= len) {
                    if (!per[j]) continue;
                    k = k < 0 ? k + len : k - len;
                }
                const Py_ssize_t nb = at[i] + (k - coord) * stride;
                const double w = (ok[nb] && nv[nb] > 1) ? 1.0 : 0.0;
                const double f = nv[nb] * w;
                tot[i] += su[nb] * f;
                tot[m + i] += su[size + nb] * f;
                tot[2 * m + i] += su[2 * size + nb] * f;
                n[i] += w;
            }
    }
    Py_END_ALLOW_THREADS
    release_all(&bs);
    return PyLong_FromSsize_t(bad);
}

static PyMethodDef methods[] = {
    {"grad", py_grad, METH_VARARGS, "Finite-difference gradients of fields sharing a validity mask."},
    {"stencil_var", py_stencil_var, METH_VARARGS, "Stencil variances of masked cell variances."},
    {"var_inputs", py_var_inputs, METH_VARARGS, "Masked cell variances of theta, u and eps_s."},
    {"criteria", py_criteria, METH_VARARGS, "Criteria and flags cell by cell."},
    {"floor_nu", py_floor_nu, METH_VARARGS, "Means and variances of the noise floor's quadratic forms."},
    {"interp", py_interp, METH_VARARGS, "Interpolation on uniform nodes (in place)."},
    {"floor_finish", py_floor_finish, METH_VARARGS, "Noise floors and below-floor masks."},
    {"theta_floor", py_theta_floor, METH_VARARGS, "Precision floor of theta per cell."},
    {"one_particle", py_one_particle, METH_VARARGS, "Neighbour sums for the cells of one particle."},
    {"stats_add", py_stats_add, METH_VARARGS, "Counts and histogram of one criterion's cells."},
    {"flag_counts", py_flag_counts, METH_VARARGS, "Cells carrying each flag bit."},
    {"below_count", py_below_count, METH_VARARGS, "Cells below their noise floor."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fastcrit", "Cell-level criteria kernels.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__fastcrit(void) { return PyModule_Create(&module); }
