/* Centre-mapping binning in two passes over the particles (neqdiag.binning's fast path).
 *
 * cell_index(pos, lo, h, shape, periodic, edge_tol, out) -> (status, particle, axis)
 *     Flat C-order cell index of each particle's centre into the writable int64
 *     buffer out (N values), as neqdiag.binning.cell_index computes it: rel =
 *     (x - lo) / h, floor, wrap on periodic axes (Python's %), clip on the others,
 *     where rel may lie edge_tol * n cells beyond the edges.
 *
 * centre_fields(pos, vel, diam, vol, weight, lo, h, shape, periodic, edge_tol, cell_volume, unbiased, out[, cells])
 *     -> (status, particle, axis)
 *     The cell fields of the centre mapping (binning.bin_particles) into the writable
 *     float64 buffer out, 12 rows of n_cells values in the order of _FIELDS in binning.py:
 *     count, n_eff, eps_s, n, d_p, u_x, theta_x, u_y, theta_y, u_z, theta_z, theta.
 *     weight None is the number average (w = 1). Sums per cell: count, volumes,
 *     diameters, w1 = sum w, w2 = sum w^2, u_k = sum w v_k * (1 / w1) (first pass) and
 *     t_k = sum w (v_k - u_k)^2 - (sum w (v_k - u_k))^2 / w1 about the cell's own mean (second pass;
 *     the corrected two-pass algorithm: the second term takes out the mean's rounding), which also notes
 *     the cells whose particles all have one velocity (theta 0, u that velocity); then the
 *     fields from them as binning._finish computes them. With cells (a writable int64 buffer of
 *     N values, or None) the cell of each particle goes there too, as cell_index gives it (the
 *     same function finds it): the precision floor's pass then need not find it again.
 *
 * status 0: ok; 1: a particle outside a non-periodic axis beyond the tolerance (particle, axis:
 * the first); 2: a non-finite coordinate; 3: more than 2^31 - 1 cells. On status != 0 nothing
 * in out is meaningful: the caller falls back to numpy, which raises its message.
 *
 * Every sum runs over the particles in input order with the same IEEE operations as
 * numpy's bincount path in binning.py (w v, ((1 w) dev) dev, w w), and every field comes
 * from the sums by the same operations as numpy's, so the results are bit-identical to the
 * numpy path; setup.py compiles with -ffp-contract=off so that no multiply-add is fused.
 * pos and vel are (N, 3) float64 with any strides; diam, vol and weight (N,).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Per-cell accumulators of 8 doubles (one 64-byte cache line), one array per pass so that
 * each pass works on half the memory (at 30^3 cells, 1.7 MB: it stays in a 2 MB L2):
 * pass 1 count, volume, diameter, w1, w2, sum w v; pass 2 u, sum w (v - u)^2. */
enum { R_COUNT, R_VOL, R_DIAM, R_W1, R_W2, R_S0 };
enum { R_U0, R_T0 = 3 };
enum { R_LEN = 8, OUT_ROWS = 12 };
/* per cell: a particle's velocity, whether all share it, and sum w (v_k - u_k) (the corrected two-pass
 * variance's term); one 64-byte line */
enum { REF_STATE = 3, REF_D0 = 4, REF_LEN = 8 };

/* Work memory (the two accumulators and the cell of each particle) is kept between calls:
 * fresh megabytes cost a page fault per 4 kB on first touch, about as much as the binning
 * itself; memory reused from the last frame is mapped already. Up to CACHE_MAX bytes are kept
 * (1M particles on 60^3 cells need 32 MB), so that a large grid does not hold its memory
 * through the later stages. It is taken and given back with the GIL held; a thread that finds
 * it taken, or a call that needs more, gets a block of its own. */
#define CACHE_MAX ((size_t)64 << 20)
static char *cached_mem = NULL;
static size_t cached_size = 0;
static int cached_busy = 0;

static char *work_take(size_t size, int *own) {
    if (!cached_busy && size <= CACHE_MAX) {
        if (cached_size < size) {
            free(cached_mem);
            cached_mem = malloc(size);
            cached_size = cached_mem ? size : 0;
        }
        if (cached_mem) {
            cached_busy = 1;
            *own = 0;
            return cached_mem;
        }
    }
    *own = 1;
    return malloc(size);
}

static void work_give(char *mem, int own) {
    if (own) free(mem);
    else cached_busy = 0;
}

static double *align_line(char *p) { return (double *)(((uintptr_t)p + 63) & ~(uintptr_t)63); }

/* floor(x) as an integer for |x| < 2^62 without a libm call (SSE2 has no rounding instruction):
 * the truncation, one less where it rounded up (negative non-integers). Exact. */
static inline Py_ssize_t ifloor(double x) {
    Py_ssize_t k = (Py_ssize_t)x;
    return (double)k > x ? k - 1 : k;
}

typedef struct {
    double lo[3], h[3], tol[3];  /* tol: edge tolerance in cells, edge_tol * n as binning.py has it */
    Py_ssize_t n[3];
    int periodic[3];
} Geometry;

/* A strided float64 view (Py_buffer with strides) */
typedef struct {
    Py_buffer buf;
    int held;
} View;

static void release(View *v, int count) {
    for (int i = 0; i < count; i++)
        if (v[i].held) { PyBuffer_Release(&v[i].buf); v[i].held = 0; }
}

/* Acquire a float64 (or int64 when want_int) buffer of ndim dims, first dim N, second cols (if 2-D). */
static int get_view(PyObject *obj, View *v, int ndim, Py_ssize_t n, Py_ssize_t cols, int writable,
                    int want_int, const char *name) {
    int flags = PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &v->buf, flags) < 0) return -1;
    v->held = 1;
    const char *fmt = v->buf.format ? v->buf.format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    int ok_fmt = want_int ? (v->buf.itemsize == 8 && (*fmt == 'q' || *fmt == 'l') && fmt[1] == 0)
                          : (v->buf.itemsize == 8 && *fmt == 'd' && fmt[1] == 0);
    if (!ok_fmt || v->buf.ndim != ndim || (n >= 0 && v->buf.shape[0] != n) ||
        (ndim == 2 && v->buf.shape[1] != cols)) {
        PyErr_Format(PyExc_ValueError, "%s: expected a %s buffer of %d dims", name,
                     want_int ? "int64" : "float64", ndim);
        return -1;
    }
    return 0;
}

#define AT(v, i) (*(const double *)((const char *)(v).buf.buf + (i) * (v).buf.strides[0]))
#define AT2(v, i, k) \
    (*(const double *)((const char *)(v).buf.buf + (i) * (v).buf.strides[0] + (k) * (v).buf.strides[1]))

static int parse_geometry(PyObject *lo, PyObject *h, PyObject *shape, PyObject *periodic, double tol,
                          Geometry *g) {
    if (!PyArg_ParseTuple(lo, "ddd", &g->lo[0], &g->lo[1], &g->lo[2])) return -1;
    if (!PyArg_ParseTuple(h, "ddd", &g->h[0], &g->h[1], &g->h[2])) return -1;
    if (!PyArg_ParseTuple(shape, "nnn", &g->n[0], &g->n[1], &g->n[2])) return -1;
    if (!PyArg_ParseTuple(periodic, "ppp", &g->periodic[0], &g->periodic[1], &g->periodic[2])) return -1;
    for (int a = 0; a < 3; a++)
        if (g->n[a] < 1) { PyErr_SetString(PyExc_ValueError, "shape must be positive"); return -1; }
    for (int a = 0; a < 3; a++) g->tol[a] = tol * (double)g->n[a];
    return 0;
}

static PyObject *status_tuple(int status, Py_ssize_t particle, int axis) {
    return Py_BuildValue("(ini)", status, particle, axis);
}

/* Software prefetch, PREFETCH particles ahead: of the accumulator records, scattered over
 * megabytes in particle order, and of the positions (streamed, but on the 2-core VM this was
 * measured on the cell index ran 2.5x faster with it). */
#if defined(__GNUC__) || defined(__clang__)
#define PREFETCH_W(p) __builtin_prefetch((p), 1, 3)
#define PREFETCH_R(p) __builtin_prefetch((p), 0, 0)
#else
#define PREFETCH_W(p) ((void)0)
#define PREFETCH_R(p) ((void)0)
#endif
#ifndef PREFETCH
#define PREFETCH 64
#endif

/* Cell along one axis of coordinate x, or -1 (outside a non-periodic axis) / -2 (non-finite). */
static inline Py_ssize_t axis_cell(double x, double lo, double h, double tol, double top, Py_ssize_t n, int per) {
    const double rel = (x - lo) / h;
    Py_ssize_t k;
    if (per) {
        /* |rel| is bounded by Snapshot's MAX_PERIODIC_IMAGES; the test also catches NaN */
        if (!(fabs(rel) < 9.0e15)) return -2;
        k = ifloor(rel);
        if ((size_t)k >= (size_t)n) {  /* wrap (rare: most positions lie in the box) */
            k %= n;
            if (k < 0) k += n;
        }
    } else {
        if (!(rel >= tol && rel <= top)) return rel == rel ? -1 : -2;
        k = ifloor(rel);  /* |rel| <= n (1 + tol): in range */
        k = k < 0 ? 0 : (k > n - 1 ? n - 1 : k);
    }
    return k;
}

/* The geometry as locals of the loops below (a struct on the stack: kept in registers). */
typedef struct {
    double lo[3], h[3], tol[3], top[3];
    Py_ssize_t n[3];
    int per[3];
    const char *base;
    Py_ssize_t s0, s1;
} Locator;

static Locator locator(const View *pos, const Geometry *g) {
    Locator L;
    for (int a = 0; a < 3; a++) {
        L.lo[a] = g->lo[a], L.h[a] = g->h[a], L.tol[a] = -g->tol[a], L.top[a] = (double)g->n[a] + g->tol[a];
        L.n[a] = g->n[a], L.per[a] = g->periodic[a];
    }
    L.base = (const char *)pos->buf.buf, L.s0 = pos->buf.strides[0], L.s1 = pos->buf.strides[1];
    return L;
}

/* Flat cell of particle i, or -1 (outside a non-periodic axis) / -2 (non-finite), *axis the axis. */
static inline Py_ssize_t particle_cell(const Locator *L, Py_ssize_t i, int *axis) {
    const char *p = L->base + i * L->s0;
#define AXIS_CELL(a) \
    axis_cell(*(const double *)(p + (a) * L->s1), L->lo[a], L->h[a], L->tol[a], L->top[a], L->n[a], L->per[a])
    const Py_ssize_t kx = AXIS_CELL(0), ky = AXIS_CELL(1), kz = AXIS_CELL(2);
#undef AXIS_CELL
    if ((kx | ky | kz) < 0) {
        *axis = kx < 0 ? 0 : (ky < 0 ? 1 : 2);
        return kx < 0 ? kx : (ky < 0 ? ky : kz);
    }
    return (kx * L->n[1] + ky) * L->n[2] + kz;
}

/* The cell of every particle into cell64 (cell_index); status 1 (outside a non-periodic axis)
 * or 2 (non-finite coordinate) with the first such particle and axis. */
static int index_pass(const View *pos, const Geometry *g, Py_ssize_t np_, int64_t *cell64, Py_ssize_t *bad,
                      int *axis) {
    const Locator L = locator(pos, g);
    for (Py_ssize_t i = 0; i < np_; i++) {
        if (i + PREFETCH < np_) PREFETCH_R(L.base + (i + PREFETCH) * L.s0);
        const Py_ssize_t c = particle_cell(&L, i, axis);
        if (c < 0) { *bad = i; return c == -1 ? 1 : 2; }
        cell64[i] = (int64_t)c;
    }
    return 0;
}

/* First pass: the cell of each particle, and the sums of count, volume, diameter, w, w^2, w v.
 * Software-pipelined: the cell of particle i + PREFETCH is found (and its record fetched) while
 * particle i is added. Status as index_pass; on status != 0 the sums are incomplete. */
static inline int first_pass_impl(const View *pos, const Geometry *g, const View *vel, const View *diam,
                                  const View *vol, const View *wt, Py_ssize_t np_, double *acc, int32_t *cell,
                                  Py_ssize_t *bad, int *axis, const int weighted) {
    const Locator L = locator(pos, g);
    for (Py_ssize_t j = 0; j < np_ + PREFETCH; j++) {
        if (j < np_) {  /* look ahead */
            if (j + PREFETCH < np_) PREFETCH_R(L.base + (j + PREFETCH) * L.s0);
            const Py_ssize_t c = particle_cell(&L, j, axis);
            if (c < 0) { *bad = j; return c == -1 ? 1 : 2; }
            cell[j] = (int32_t)c;
            PREFETCH_W(acc + c * R_LEN);
        }
        const Py_ssize_t i = j - PREFETCH;
        if (i < 0) continue;
        double *r = acc + (Py_ssize_t)cell[i] * R_LEN;
        r[R_COUNT] += 1.0;
        r[R_VOL] += AT(*vol, i);
        r[R_DIAM] += AT(*diam, i);
        if (weighted) {
            const double w = AT(*wt, i);
            r[R_W1] += w;
            r[R_W2] += w * w;
            for (int k = 0; k < 3; k++) r[R_S0 + k] += w * AT2(*vel, i, k);
        } else {
            for (int k = 0; k < 3; k++) r[R_S0 + k] += AT2(*vel, i, k);
        }
    }
    return 0;
}

/* first_pass_impl compiled once per weighting */
static int first_pass(const View *pos, const Geometry *g, const View *vel, const View *diam, const View *vol,
                      const View *wt, Py_ssize_t np_, double *acc, int32_t *cell, Py_ssize_t *bad, int *axis) {
    if (wt) return first_pass_impl(pos, g, vel, diam, vol, wt, np_, acc, cell, bad, axis, 1);
    return first_pass_impl(pos, g, vel, diam, vol, wt, np_, acc, cell, bad, axis, 0);
}

/* Between the passes: w1, w2 for number weighting, the means u = (sum w v) * (1 / w1), and the
 * second accumulator zeroed; every cell's reference velocity unset (see second_pass). */
static void cell_means(double *acc, double *acc2, double *ref, Py_ssize_t ncell, int weighted) {
    for (Py_ssize_t c = 0; c < ncell; c++) {
        ref[c * REF_LEN + REF_STATE] = -1.0;
        for (int k = 0; k < 3; k++) ref[c * REF_LEN + REF_D0 + k] = 0.0;
        double *r = acc + c * R_LEN;
        if (!weighted) r[R_W1] = r[R_W2] = r[R_COUNT];
        const double inv = r[R_W1] > 0 ? 1.0 / r[R_W1] : NAN;
        for (int k = 0; k < 3; k++) {
            acc2[c * R_LEN + R_U0 + k] = r[R_S0 + k] * inv;
            acc2[c * R_LEN + R_T0 + k] = 0.0;
        }
    }
}

/* Second pass: sum w (v - u)^2 about each cell's own mean; and whether every particle of a cell
 * has the velocity of its first (ref: that velocity and a state, -1 none seen, 0 all alike so far,
 * 1 not): such a cell's theta is 0 and its u that velocity, exactly (binning._identical). */
static void second_pass(const View *vel, const View *wt, Py_ssize_t np_, double *acc2, double *ref,
                        const int32_t *cell) {
    for (Py_ssize_t i = 0; i < np_; i++) {
        if (i + PREFETCH < np_) {
            PREFETCH_W(acc2 + (Py_ssize_t)cell[i + PREFETCH] * R_LEN);
            PREFETCH_W(ref + (Py_ssize_t)cell[i + PREFETCH] * REF_LEN);
        }
        double *r = acc2 + (Py_ssize_t)cell[i] * R_LEN, *q = ref + (Py_ssize_t)cell[i] * REF_LEN;
        const double w = wt ? AT(*wt, i) : 1.0;
        const double v0 = AT2(*vel, i, 0), v1 = AT2(*vel, i, 1), v2 = AT2(*vel, i, 2);
        if (q[REF_STATE] < 0) {
            q[0] = v0, q[1] = v1, q[2] = v2;
            q[REF_STATE] = 0.0;
        } else if (v0 != q[0] || v1 != q[1] || v2 != q[2]) {
            q[REF_STATE] = 1.0;
        }
        for (int k = 0; k < 3; k++) {
            const double dev = AT2(*vel, i, k) - r[R_U0 + k];
            r[R_T0 + k] += w * dev * dev;  /* (1 w) dev dev as numpy's share * weight * dev * dev */
            q[REF_D0 + k] += w * dev;
        }
    }
}

static PyObject *py_cell_index(PyObject *self, PyObject *args) {
    PyObject *pos_o, *lo, *h, *shape, *periodic, *out_o;
    double tol;
    if (!PyArg_ParseTuple(args, "OOOOOdO", &pos_o, &lo, &h, &shape, &periodic, &tol, &out_o)) return NULL;
    Geometry g;
    if (parse_geometry(lo, h, shape, periodic, tol, &g) < 0) return NULL;
    View v[2];
    memset(v, 0, sizeof v);
    if (get_view(pos_o, &v[0], 2, -1, 3, 0, 0, "pos") < 0) { release(v, 2); return NULL; }
    const Py_ssize_t np_ = v[0].buf.shape[0];
    if (get_view(out_o, &v[1], 1, np_, 0, 1, 1, "out") < 0) { release(v, 2); return NULL; }
    if (!PyBuffer_IsContiguous(&v[1].buf, 'C')) {
        PyErr_SetString(PyExc_ValueError, "out must be contiguous");
        release(v, 2);
        return NULL;
    }
    int status, axis = 0;
    Py_ssize_t bad = 0;
    Py_BEGIN_ALLOW_THREADS
    status = index_pass(&v[0], &g, np_, (int64_t *)v[1].buf.buf, &bad, &axis);
    Py_END_ALLOW_THREADS
    release(v, 2);
    return status_tuple(status, bad, axis);
}

/* The fields from the sums, one cell at a time, with numpy's operations in binning._finish. */
static void finish(const double *acc, const double *acc2, const double *ref, Py_ssize_t ncell, double cell_volume,
                   int unbiased, double *out) {
    double *count = out, *n_eff = out + ncell, *eps_s = out + 2 * ncell, *n = out + 3 * ncell,
           *d_p = out + 4 * ncell;
    for (Py_ssize_t c = 0; c < ncell; c++) {
        const double *r = acc + c * R_LEN, *r2 = acc2 + c * R_LEN;
        const double cnt = r[R_COUNT], w1 = r[R_W1], w2 = r[R_W2];
        count[c] = cnt;
        n_eff[c] = w2 > 0 ? w1 * w1 / w2 : 0.0;
        eps_s[c] = r[R_VOL] / cell_volume;
        n[c] = cnt / cell_volume;
        d_p[c] = r[R_DIAM] * (cnt > 0 ? 1.0 / cnt : NAN);
        const double inv = w1 > 0 ? 1.0 / w1 : NAN;
        const double dof = unbiased ? w1 - w2 * inv : w1;
        const double inv_dof = dof > 0 ? 1.0 / dof : NAN;
        const int single = w1 > 0 && !(dof > 0);  /* one particle: theta = 0 (seed) */
        const double *q = ref + c * REF_LEN;
        const int same = w1 > 0 && q[REF_STATE] == 0.0;  /* one velocity: u is it, theta 0, exactly */
        double th[3];
        for (int k = 0; k < 3; k++) {
            /* binning._corrected: sum w dev^2 - (sum w dev)^2 / w1, the first where rounding took it below 0 */
            const double t = r2[R_T0 + k], s = q[REF_D0 + k], tc = t - s * s * inv;
            th[k] = single || same ? 0.0 : (tc >= 0 ? tc : t) * inv_dof;
            out[(5 + 2 * k) * ncell + c] = same ? q[k] : r2[R_U0 + k];
            out[(6 + 2 * k) * ncell + c] = th[k];
        }
        out[11 * ncell + c] = (th[0] + th[1] + th[2]) / 3.0;
    }
}

static PyObject *py_centre_fields(PyObject *self, PyObject *args) {
    PyObject *pos_o, *vel_o, *diam_o, *vol_o, *wt_o, *lo, *h, *shape, *periodic, *out_o, *cells_o = Py_None;
    double tol, cell_volume;
    int unbiased;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOddpO|O", &pos_o, &vel_o, &diam_o, &vol_o, &wt_o, &lo, &h, &shape,
                          &periodic, &tol, &cell_volume, &unbiased, &out_o, &cells_o))
        return NULL;
    Geometry g;
    if (parse_geometry(lo, h, shape, periodic, tol, &g) < 0) return NULL;
    Py_ssize_t ncell, nout;
    if (__builtin_mul_overflow(g.n[0], g.n[1], &ncell) || __builtin_mul_overflow(ncell, g.n[2], &ncell) ||
        __builtin_mul_overflow(ncell, (Py_ssize_t)OUT_ROWS, &nout)) {
        PyErr_SetString(PyExc_OverflowError, "grid too large");  /* a wrapped product would pass the size check */
        return NULL;
    }
    View v[7];
    memset(v, 0, sizeof v);
    if (get_view(pos_o, &v[0], 2, -1, 3, 0, 0, "pos") < 0) goto fail;
    const Py_ssize_t np_ = v[0].buf.shape[0];
    if (get_view(vel_o, &v[1], 2, np_, 3, 0, 0, "vel") < 0 || get_view(diam_o, &v[2], 1, np_, 0, 0, 0, "diam") < 0 ||
        get_view(vol_o, &v[3], 1, np_, 0, 0, 0, "vol") < 0 ||
        (wt_o != Py_None && get_view(wt_o, &v[4], 1, np_, 0, 0, 0, "weight") < 0) ||
        get_view(out_o, &v[5], 1, nout, 0, 1, 0, "out") < 0 ||
        (cells_o != Py_None && get_view(cells_o, &v[6], 1, np_, 0, 1, 1, "cells") < 0))
        goto fail;
    if (!PyBuffer_IsContiguous(&v[5].buf, 'C') || (cells_o != Py_None && !PyBuffer_IsContiguous(&v[6].buf, 'C'))) {
        PyErr_SetString(PyExc_ValueError, "out and cells must be contiguous");
        goto fail;
    }
    int64_t *cells_out = cells_o != Py_None ? (int64_t *)v[6].buf.buf : NULL;
    if (ncell > INT32_MAX) {  /* 2^31 cells would need 128 GB of accumulators: leave it to numpy */
        release(v, 7);
        return status_tuple(3, 0, 0);
    }
    const size_t acc_bytes = (size_t)ncell * R_LEN * sizeof(double);
    const size_t ref_bytes = (size_t)ncell * REF_LEN * sizeof(double);
    int own;
    char *mem = work_take(2 * acc_bytes + ref_bytes + 64 + (size_t)np_ * sizeof(int32_t), &own);
    if (!mem) { release(v, 7); return PyErr_NoMemory(); }
    double *acc = align_line(mem), *acc2 = acc + (size_t)ncell * R_LEN;
    double *ref = acc2 + (size_t)ncell * R_LEN;
    int32_t *cell = (int32_t *)(ref + (size_t)ncell * REF_LEN);
    const View *wt = wt_o != Py_None ? &v[4] : NULL;
    int status, axis = 0;
    Py_ssize_t bad = 0;
    Py_BEGIN_ALLOW_THREADS
    memset(acc, 0, acc_bytes);
    status = first_pass(&v[0], &g, &v[1], &v[2], &v[3], wt, np_, acc, cell, &bad, &axis);
    if (status == 0) {
        if (cells_out)
            for (Py_ssize_t i = 0; i < np_; i++) cells_out[i] = (int64_t)cell[i];
        cell_means(acc, acc2, ref, ncell, wt != NULL);
        second_pass(&v[1], wt, np_, acc2, ref, cell);
        finish(acc, acc2, ref, ncell, cell_volume, unbiased, (double *)v[5].buf.buf);
    }
    Py_END_ALLOW_THREADS
    work_give(mem, own);
    release(v, 7);
    return status_tuple(status, bad, axis);
fail:
    release(v, 7);
    return NULL;
}

static PyMethodDef methods[] = {
    {"cell_index", py_cell_index, METH_VARARGS, "Flat centre cell index of each particle."},
    {"centre_fields", py_centre_fields, METH_VARARGS, "Cell fields of the centre mapping, two passes."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fastbin", "Centre-mapping binning kernels.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__fastbin(void) { return PyModule_Create(&module); }
