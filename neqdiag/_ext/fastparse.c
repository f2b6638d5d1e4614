/* Fast parser for whitespace-separated numeric tables (the atom block of a text dump).
 *
 * parse_block(src, out, nrows, ncols) reads nrows lines of ncols numbers from the
 * bytes-like src into the writable float64 buffer out (nrows * ncols doubles).
 * Returns (status, consumed, row, col):
 *   status 0: ok; consumed = bytes used, up to and including the last newline
 *   status 1: a line has too few numbers (row, col: where)
 *   status 2: a line has too many numbers
 *   status 3: a token is not a number
 *   status 4: the input ends before nrows lines (row = lines read)
 *
 * parse_columns(src, nrows, ncols, targets) makes the same pass but stores only the
 * columns asked for, each where the caller wants it (a column of an (N, 3) array, a
 * 1-D array), and skips the others (any printable token). On request it checks that a
 * column holds integers (and writes them as int64 too), tracks a column's smallest and
 * largest value, and writes the velocity quantum of each value: the unit of its last
 * printed digit, from the decade of its leading digit and the column's format, which
 * it reads, as precision.detect_digits does, from the column's first SAMPLE_ROWS tokens
 * that are not an exact zero (a printed 0 tells nothing of the format) and the zeros before.
 *
 * Numbers are converted exactly: a decimal mantissa m <= 2^53 times a power of ten of
 * at most 22 is one correctly rounded IEEE operation (Clinger's fast path); every
 * other token goes to strtod, which rounds correctly too.
 */
#define _GNU_SOURCE  /* memrchr */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <stdint.h>

static const double POW10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* Whether a token has the form Python's float() accepts without help: [sign] digits, '.', exponent,
 * or inf / infinity / nan in any case. strtod alone would also take leading whitespace (vertical
 * tab, form feed), hexadecimal "0x10" and "nan(...)", which float() refuses. */
static int plain_token(const char *b, size_t len) {
    size_t i = 0;
    if (i < len && (b[i] == '+' || b[i] == '-')) i++;
    if (i == len) return 0;
    if ((b[i] | 32) == 'i' || (b[i] | 32) == 'n') {
        static const char *words[3] = {"inf", "infinity", "nan"};
        for (int w = 0; w < 3; w++) {
            size_t n = strlen(words[w]);
            if (len - i != n) continue;
            size_t k = 0;
            while (k < n && (b[i + k] | 32) == words[w][k]) k++;
            if (k == n) return 1;
        }
        return 0;
    }
    for (; i < len; i++) {
        char c = b[i];
        if (!((c >= '0' && c <= '9') || c == '.' || c == 'e' || c == 'E' || c == '+' || c == '-')) return 0;
    }
    return 1;
}

/* Parse one number starting at p (no leading blanks), ending before end.
 * On success store it in *val and return the pointer past it; NULL if not a number. */
static const char *parse_number(const char *p, const char *end, double *val) {
    const char *start = p;
    int neg = 0;
    if (p < end && (*p == '-' || *p == '+')) { neg = (*p == '-'); p++; }
    unsigned long long mant = 0;
    int ndig = 0, exp10 = 0, any = 0;
    while (p < end && *p >= '0' && *p <= '9') {
        if (ndig < 19) { mant = mant * 10 + (unsigned)(*p - '0'); if (mant) ndig++; }
        else exp10++;
        p++; any = 1;
    }
    if (p < end && *p == '.') {
        p++;
        while (p < end && *p >= '0' && *p <= '9') {
            if (ndig < 19) { mant = mant * 10 + (unsigned)(*p - '0'); if (mant) ndig++; exp10--; }
            p++; any = 1;
        }
    }
    if (!any) goto slow;
    if (p < end && (*p == 'e' || *p == 'E')) {
        const char *q = p + 1;
        int eneg = 0, e = 0, edig = 0;
        if (q < end && (*q == '-' || *q == '+')) { eneg = (*q == '-'); q++; }
        while (q < end && *q >= '0' && *q <= '9') { if (e < 100000) e = e * 10 + (*q - '0'); q++; edig++; }
        if (!edig) goto slow;
        exp10 += eneg ? -e : e;
        p = q;
    }
    if (p < end && !(*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')) goto slow;
    if (ndig <= 15 && exp10 >= -22 && exp10 <= 22) {
        double d = (double)mant;  /* exact: mant < 2^53 */
        d = exp10 < 0 ? d / POW10[-exp10] : d * POW10[exp10];
        *val = neg ? -d : d;
        return p;
    }
slow: {
        /* strtod needs a terminated string: copy the token */
        const char *q = start;
        while (q < end && !(*q == ' ' || *q == '\t' || *q == '\n' || *q == '\r')) q++;
        size_t len = (size_t)(q - start);
        if (len == 0) return NULL;
        char small[256];
        char *buf = len < sizeof small ? small : (char *)malloc(len + 1);
        if (!buf) return NULL;
        memcpy(buf, start, len);
        buf[len] = 0;
        char *stop;
        double d = strtod(buf, &stop);
        int ok = (stop == buf + len) && memchr(buf, 0, len) == NULL && plain_token(buf, len);
        if (buf != small) free(buf);
        if (!ok) return NULL;
        *val = d;
        return q;
    }
}


/* ---- parse_columns ---------------------------------------------------------------- */

#define SAMPLE_ROWS 100   /* rows whose printed form is read (lammps_block._SAMPLE_LINES) */
#define P10_OFFSET 340    /* precision._OFFSET: P10[k] is the double nearest 10^(k - 340) */
#define P10_LEN 649
#define FIXQ_LEN 401
static double P10[P10_LEN];
static double FIXQ[FIXQ_LEN];  /* Python's 10.0 ** -d: the quantum of a '%.<d>f' column */
static int have_p10 = 0;

static const unsigned long long U10[21] = {1ULL, 10ULL, 100ULL, 1000ULL, 10000ULL, 100000ULL, 1000000ULL,
    10000000ULL, 100000000ULL, 1000000000ULL, 10000000000ULL, 100000000000ULL, 1000000000000ULL,
    10000000000000ULL, 100000000000000ULL, 1000000000000000ULL, 10000000000000000ULL,
    100000000000000000ULL, 1000000000000000000ULL, 10000000000000000000ULL, 0xFFFFFFFFFFFFFFFFULL};

#define IS_DIGIT(c) ((unsigned char)((c) - '0') < 10)

/* Eight digits at once (SWAR, as in Lemire's fast_float): the digit loop's chain of
 * multiply-adds, one per digit, was the parser's bottleneck. */
static inline uint64_t load8(const char *p) {
    uint64_t v;
    memcpy(&v, p, 8);
    return v;
}

static inline int all_digits8(uint64_t v) {
    return ((v & 0xF0F0F0F0F0F0F0F0ULL) | (((v + 0x0606060606060606ULL) & 0xF0F0F0F0F0F0F0F0ULL) >> 4)) ==
           0x3333333333333333ULL;
}

static inline uint64_t value8(uint64_t v) {  /* the 8 digits of v, first digit in the lowest byte */
    v -= 0x3030303030303030ULL;
    v = (v * 10) + (v >> 8);
    return (((v & 0x000000FF000000FFULL) * 0x000F424000000064ULL) +
            (((v >> 16) & 0x000000FF000000FFULL) * 0x0000271000000001ULL)) >> 32;
}

/* Digits of m > 0 (floor(log10 m) + 1). */
static inline int ndigits(unsigned long long m) {
    int t = ((64 - __builtin_clzll(m)) * 1233) >> 12;
    return t + (m >= U10[t]);
}
#define IS_BLANK(c) ((c) == ' ' || (c) == '\t' || (c) == '\r')
#define ENDS_TOKEN(c) (IS_BLANK(c) || (c) == '\n')

typedef struct {
    double *out;            /* where the column goes (NULL: skip it) */
    Py_ssize_t stride;      /* doubles between rows */
    int check;              /* 1: integer, 2: non-negative integer */
    double *dec;            /* the velocity quantum of each value, or NULL (see settle) */
    Py_ssize_t dstride;
    long long *ints;        /* the value as an integer too (id, type), or NULL */
    int minmax;             /* track the smallest and largest value */
    double mn, mx;
    int settled, qdigits;   /* the printed format is known (after SAMPLE_ROWS nonzero tokens) */
    Py_ssize_t nsample;     /* nonzero tokens read into the format so far */
    double qfixed;          /* >= 0: the quantum of a fixed-point column */
    Py_ssize_t bad;         /* first row failing the integer check, -1 if none */
    int seen, sig, dmin, dmax, anyexp;  /* printed form over the sample */
} target_t;

/* Decade index of a nonzero finite |v| exactly as precision.velocity_quantum finds it:
 * floor(log10 v) + offset, clipped, then corrected against the correctly rounded powers. */
static double decade_of_value(double v) {
    v = fabs(v);
    if (v == 0 || !isfinite(v)) return NAN;
    double f = floor(log10(v)) + P10_OFFSET;
    long d = f < 1 ? 1 : f > P10_LEN - 2 ? P10_LEN - 2 : (long)f;
    d -= v < P10[d];
    d += v >= P10[d + 1];
    return (double)d;
}

/* The printed form of one token, as detect_digits' regular expression reads it:
 * [+-]? digits* (. digits*)? ([eE] [+-]? digits+)?, with at least one mantissa digit. */
static int token_stats(const char *s, const char *e, target_t *t) {
    const char *p = s;
    if (p < e && (*p == '+' || *p == '-')) p++;
    int sig = 0, dec = 0, nd = 0, exp = 0;
    for (; p < e && IS_DIGIT(*p); p++, nd++) if (sig || *p != '0') sig++;
    if (p < e && *p == '.') {
        p++;
        for (; p < e && IS_DIGIT(*p); p++, nd++, dec++) if (sig || *p != '0') sig++;
    }
    if (p < e && (*p == 'e' || *p == 'E')) {
        const char *q = p + 1;
        if (q < e && (*q == '+' || *q == '-')) q++;
        const char *q0 = q;
        while (q < e && IS_DIGIT(*q)) q++;
        if (q == q0) return -1;
        p = q;
        exp = 1;
    }
    if (p != e || nd == 0) return -1;
    if (!t->seen || dec < t->dmin) t->dmin = dec;
    if (!t->seen || dec > t->dmax) t->dmax = dec;
    if (sig > t->sig) t->sig = sig;
    t->anyexp |= exp;
    t->seen = 1;
    return sig;
}

/* One number at p, which the caller knows is followed, at the latest, by a newline before
 * end. Returns the pointer past it (NULL: not a number); *dec gets its decade index. */
/* The value m 10^ex (m <= 2^53, |ex| <= 22: one correctly rounded operation) and, if asked, the
 * decade index of its leading digit; shared by the scalar and the SIMD token parsers. */
static inline void fast_value(uint64_t m, int ex, int neg, double *val, double *dec, int want_dec) {
    double d = (double)m;  /* exact: m <= 2^53 */
    d = ex < 0 ? d / POW10[-ex] : d * POW10[ex];
    *val = neg ? -d : d;
    if (!want_dec) return;
    if (m == 0) {
        *dec = NAN;
        return;
    }
    int k = ndigits(m);
    /* up to 15 digits the double lies in the decade of its text (the gap to the next power of ten,
     * >= 1e-15 relative, is wider than the rounding); else ask the value */
    *dec = k <= 15 ? (double)(k - 1 + ex + P10_OFFSET) : decade_of_value(*val);
}

static inline const char *number(const char *p, const char *end, double *val, double *dec, int want_dec) {
    const char *s = p;
    int neg = 0;
    if (*p == '-') { neg = 1; p++; }
    else if (*p == '+') p++;
    unsigned long long m = 0;  /* wraps past 19 digits: such tokens go the slow way below */
    const char *d0 = p;
    while (end - p >= 8 && all_digits8(load8(p))) { m = m * 100000000ULL + value8(load8(p)); p += 8; }
    while (IS_DIGIT(*p)) { m = m * 10 + (unsigned)(*p - '0'); p++; }
    int nint = (int)(p - d0), nfrac = 0;
    if (*p == '.') {
        const char *f0 = ++p;
        while (end - p >= 8 && all_digits8(load8(p))) { m = m * 100000000ULL + value8(load8(p)); p += 8; }
        while (IS_DIGIT(*p)) { m = m * 10 + (unsigned)(*p - '0'); p++; }
        nfrac = (int)(p - f0);
    }
    int nd = nint + nfrac, ex = 0;
    if (nd == 0 || nd > 19) goto slow;  /* 19 digits always fit 64 bits */
    if (*p == 'e' || *p == 'E') {
        const char *q = p + 1;
        int eneg = 0;
        if (*q == '-' || *q == '+') { eneg = (*q == '-'); q++; }
        const char *e0 = q;
        while (IS_DIGIT(*q) && q - e0 < 5) { ex = ex * 10 + (*q - '0'); q++; }
        if (q == e0 || IS_DIGIT(*q)) goto slow;
        if (eneg) ex = -ex;
        p = q;
    }
    if (!ENDS_TOKEN(*p)) goto slow;
    ex -= nfrac;
    if (m > (1ULL << 53) || ex < -22 || ex > 22) goto slow;
    fast_value(m, ex, neg, val, dec, want_dec);
    return p;
slow:
    p = parse_number(s, end, val);
    if (p && want_dec) *dec = decade_of_value(*val);
    return p;
}

#if defined(__SSE2__)
#include <emmintrin.h>
#define HAVE_SIMD 1

/* KEEP[k]: the k highest bytes of a little-endian word (the last k bytes in memory). */
static const uint64_t KEEP[9] = {0, 0xFF00000000000000ULL, 0xFFFF000000000000ULL, 0xFFFFFF0000000000ULL,
    0xFFFFFFFF00000000ULL, 0xFFFFFFFFFF000000ULL, 0xFFFFFFFFFFFF0000ULL, 0xFFFFFFFFFFFFFF00ULL, ~0ULL};

/* The k <= 16 digits at ptr as an integer, without a branch on k: the two words that end at
 * ptr + k are loaded, the bytes before ptr replaced by '0'. Reads ptr + k - 16 .. ptr + k - 1. */
static inline uint64_t digits16(const char *ptr, int k) {
    int kl = k < 8 ? k : 8, kh = k - kl;
    uint64_t lo = load8(ptr + k - 8), hi = load8(ptr + k - 16);
    lo = (lo & KEEP[kl]) | (0x3030303030303030ULL & ~KEEP[kl]);
    hi = (hi & KEEP[kh]) | (0x3030303030303030ULL & ~KEEP[kh]);
    return value8(hi) * 100000000ULL + value8(lo);
}

/* A token of at most 15 characters, classified 16 bytes at a time (the scalar loops' exits
 * on every digit, dot and blank were mispredicted branches). Needs p - 16 and p + 15 inside
 * the buffer. Returns NULL to let the scalar parser decide (long, odd or inexact tokens). */
static inline const char *number_simd(const char *p, double *val, double *dec, int want_dec) {
    __m128i x = _mm_loadu_si128((const __m128i *)p);
    unsigned mend = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(x, _mm_set1_epi8(0x20)), x));
    if (!mend) return NULL;
    int len = __builtin_ctz(mend);
    char c = p[len];
    if (!ENDS_TOKEN(c)) return NULL;
    unsigned in = (1u << len) - 1;
    unsigned me = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_or_si128(x, _mm_set1_epi8(0x20)),
                                                             _mm_set1_epi8('e'))) & in;
    __m128i d = _mm_sub_epi8(x, _mm_set1_epi8('0'));
    unsigned mdig = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(d, _mm_set1_epi8(9)), d));
    unsigned mdot = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(x, _mm_set1_epi8('.')));
    int neg = p[0] == '-', sgn = neg | (p[0] == '+');
    int mant_end = me ? __builtin_ctz(me) : len;
    unsigned mant = ((1u << mant_end) - 1) & ~((1u << sgn) - 1);
    mdot &= mant;
    unsigned dot = mdot & (0u - mdot);
    if (mant & ~mdig & ~dot) return NULL;
    int dpos = dot ? __builtin_ctz(dot) : mant_end;
    int ni = dpos - sgn, nf = dot ? mant_end - dpos - 1 : 0;
    if (ni + nf == 0) return NULL;
    int ex = 0;
    if (me) {  /* [eE][+-]?digits up to the end of the token */
        const char *q = p + mant_end + 1, *e = p + len;
        int eneg = 0;
        if (q < e && (*q == '-' || *q == '+')) { eneg = *q == '-'; q++; }
        if (q == e || e - q > 5) return NULL;
        for (; q < e; q++) {
            if (!IS_DIGIT(*q)) return NULL;
            ex = ex * 10 + (*q - '0');
        }
        if (eneg) ex = -ex;
    }
    /* the common shapes (one digit before the point; an integer) skip their empty halves:
     * these branches follow the column, so they are predicted; the length of a part is not */
    uint64_t m = ni <= 1 ? (ni ? (uint64_t)(p[sgn] - '0') : 0) : digits16(p + sgn, ni);
    if (nf) m = m * U10[nf] + digits16(p + dpos + 1, nf);
    ex -= nf;
    if (m > (1ULL << 53) || ex < -22 || ex > 22) return NULL;
    fast_value(m, ex, neg, val, dec, want_dec);
    return p + len;
}

/* Skip a printable token (a column not stored); NULL if it holds another byte. */
static inline const char *skip_simd(const char *p) {
    __m128i x = _mm_loadu_si128((const __m128i *)p);
    unsigned mend = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_min_epu8(x, _mm_set1_epi8(0x20)), x));
    if (!mend) return NULL;
    int len = __builtin_ctz(mend);
    unsigned odd = (unsigned)_mm_movemask_epi8(_mm_or_si128(x, _mm_cmpeq_epi8(x, _mm_set1_epi8(0x7f))));
    if ((odd & ((1u << len) - 1)) || !ENDS_TOKEN(p[len])) return NULL;
    return p + len;
}
#else
#define HAVE_SIMD 0
#endif

typedef struct {
    int status;
    Py_ssize_t row, col, consumed;
    int nonfinite;
} result_t;

/* The quantum of a value of decade index d (NaN: zero), as precision.velocity_quantum gives it. */
static inline double quantum_of(const target_t *tg, double d) {
    if (isnan(d)) return 0.0;
    if (tg->qfixed >= 0) return tg->qfixed;
    long idx = (long)d - (tg->qdigits - 1);
    return P10[idx < 0 ? 0 : idx > P10_LEN - 1 ? P10_LEN - 1 : idx];
}

/* The format of a quantum column from its sample (precision.fmt_from_stats' rule); the
 * decades stored in its first nrows rows become quanta, the next values are written as quanta. */
static void settle_one(target_t *tg, Py_ssize_t nrows) {
    {
        if (!tg->dec || tg->settled) return;
        if (tg->seen && !tg->anyexp && tg->dmin == tg->dmax && tg->dmin > 0) {
            tg->qfixed = tg->dmin < FIXQ_LEN ? FIXQ[tg->dmin] : 0.0;
            tg->qdigits = tg->dmin;
        } else {
            tg->qfixed = -1;
            tg->qdigits = tg->sig > 1 ? tg->sig : 1;
        }
        for (Py_ssize_t i = 0; i < nrows; i++) tg->dec[i * tg->dstride] = quantum_of(tg, tg->dec[i * tg->dstride]);
        tg->settled = 1;
    }
}

static void settle(target_t *t, Py_ssize_t ncols, Py_ssize_t nrows) {
    for (Py_ssize_t j = 0; j < ncols; j++) settle_one(&t[j], nrows);
}

/* One parsed value (from the token [s, e)) into its target. */
static inline void store(target_t *tg, result_t *r, Py_ssize_t row, double v, double d, const char *s, const char *e) {
    if (!isfinite(v)) r->nonfinite = 1;
    tg->out[row * tg->stride] = v;
    if (tg->dec) {
        if (tg->settled) tg->dec[row * tg->dstride] = quantum_of(tg, d);
        else {
            tg->dec[row * tg->dstride] = d;
            if (token_stats(s, e, tg) > 0 && ++tg->nsample == SAMPLE_ROWS) settle_one(tg, row + 1);
        }
    }
    if (tg->minmax) {
        tg->mn = v < tg->mn ? v : tg->mn;
        tg->mx = v > tg->mx ? v : tg->mx;
    }
    if (tg->ints) tg->ints[row] = fabs(v) < 9223372036854775808.0 ? (long long)v : 0;
    if (tg->check && tg->bad < 0) {
        int ok = fabs(v) < 9223372036854775808.0 && (double)(long long)v == v && (tg->check == 1 || v >= 0);
        if (!ok) tg->bad = row;
    }
}

/* Rows [row0, nrows) from [p, lim), where lim - 1 holds a newline (so no scan passes it).
 * Returns the pointer after the last row read; sets r->status on error. */
static const char *rows(const char *p, const char *lim, Py_ssize_t row0, Py_ssize_t nrows, Py_ssize_t ncols,
                        target_t *t, result_t *r) {
    Py_ssize_t row, col = 0;
    const char *simd_lo = p + 16, *simd_hi = lim - 16;  /* 16 bytes either side stay inside */
    for (row = row0; row < nrows && p < lim; row++) {
        for (col = 0;; col++) {
            while (IS_BLANK(*p)) p++;
            if (*p == '\n') break;
            if (col >= ncols) { r->status = 2; goto done; }
            target_t *tg = &t[col];
            if (!tg->out) {  /* skipped column: any printable token */
#if HAVE_SIMD
                if (p >= simd_lo && p <= simd_hi) {
                    const char *q = skip_simd(p);
                    if (q) { p = q; continue; }
                }
#endif
                while ((unsigned char)(*p - 0x21) < 0x5e) p++;
                if (!ENDS_TOKEN(*p)) { r->status = 3; goto done; }
                continue;
            }
            double v, d = 0;
            const char *s = p, *q = NULL;
#if HAVE_SIMD
            if (p >= simd_lo && p <= simd_hi) q = number_simd(p, &v, &d, tg->dec != NULL);
#endif
            p = q ? q : number(p, lim, &v, &d, tg->dec != NULL);
            if (!p) { r->status = 3; goto done; }
            store(tg, r, row, v, d, s, p);
        }
        if (col < ncols) { r->status = 1; goto done; }
        p++;  /* the newline */
    }
done:
    r->row = row;
    r->col = col;
    return p;
}


static void parse_all(const char *base, Py_ssize_t len, Py_ssize_t nrows, Py_ssize_t ncols, target_t *t,
                      result_t *r) {
    r->status = 0;
    r->nonfinite = 0;
    const char *end = base + len;
    const char *nl = len ? memrchr(base, '\n', (size_t)len) : NULL;
    const char *lim = nl ? nl + 1 : base;
    const char *p = rows(base, lim, 0, nrows, ncols, t, r);
    r->consumed = (Py_ssize_t)(p - base);
    if (r->status || r->row >= nrows) return;
    if (lim == end) { r->status = 4; return; }
    /* an unterminated last line: parse a copy that ends with a newline */
    size_t tail = (size_t)(end - lim);
    char *tmp = (char *)malloc(tail + 1);
    if (!tmp) { r->status = 3; return; }
    memcpy(tmp, lim, tail);
    tmp[tail] = '\n';
    Py_ssize_t row0 = r->row;
    const char *q = rows(tmp, tmp + tail + 1, row0, nrows, ncols, t, r);
    r->consumed = (Py_ssize_t)(lim - base) + (Py_ssize_t)(q - tmp);
    free(tmp);
    if (r->consumed > len) r->consumed = len;  /* the newline added above */
    if (r->status) return;
    if (r->row < nrows) { r->status = 4; r->row = row0 + 1; }
}

static void parse_settled(const char *base, Py_ssize_t len, Py_ssize_t nrows, Py_ssize_t ncols, target_t *t,
                          result_t *r) {
    parse_all(base, len, nrows, ncols, t, r);
    if (!r->status) settle(t, ncols, nrows);  /* columns with fewer nonzero tokens than the sample */
}

static PyObject *parse_block(PyObject *self, PyObject *args) {
    Py_buffer src, out;
    Py_ssize_t nrows, ncols;
    if (!PyArg_ParseTuple(args, "y*w*nn", &src, &out, &nrows, &ncols)) return NULL;
    if (nrows < 0 || ncols < 1 || out.len / (Py_ssize_t)sizeof(double) / ncols < nrows) {
        PyBuffer_Release(&src); PyBuffer_Release(&out);
        PyErr_SetString(PyExc_ValueError, "output buffer too small");
        return NULL;
    }
    target_t *t = (target_t *)calloc((size_t)ncols, sizeof(target_t));
    if (!t) { PyBuffer_Release(&src); PyBuffer_Release(&out); return PyErr_NoMemory(); }
    for (Py_ssize_t j = 0; j < ncols; j++) {
        t[j].out = (double *)out.buf + j;
        t[j].stride = ncols;
        t[j].bad = -1;
    }
    result_t r;
    Py_BEGIN_ALLOW_THREADS
    parse_all((const char *)src.buf, src.len, nrows, ncols, t, &r);
    Py_END_ALLOW_THREADS
    free(t);
    PyBuffer_Release(&src);
    PyBuffer_Release(&out);
    return Py_BuildValue("innn", r.status, r.consumed, r.row, r.col);
}

/* A writable float64 buffer with room for nrows values from offset, stride apart. */
static double *target_buffer(PyObject *obj, Py_ssize_t off, Py_ssize_t stride, Py_ssize_t nrows, Py_buffer *view) {
    if (PyObject_GetBuffer(obj, view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return NULL;
    Py_ssize_t n = view->len / (Py_ssize_t)sizeof(double);
    if (off < 0 || stride < 1 || (nrows > 0 && (off >= n || (n - 1 - off) / stride < nrows - 1))) {
        PyBuffer_Release(view);
        PyErr_SetString(PyExc_ValueError, "target buffer too small");
        return NULL;
    }
    return (double *)view->buf + off;
}

static PyObject *parse_columns(PyObject *self, PyObject *args) {
    Py_buffer src;
    Py_ssize_t nrows, ncols;
    PyObject *spec;
    if (!PyArg_ParseTuple(args, "y*nnO", &src, &nrows, &ncols, &spec)) return NULL;
    PyObject *seq = PySequence_Fast(spec, "targets must be a sequence");
    target_t *t = NULL;
    Py_buffer *views = NULL;
    int nviews = 0;
    PyObject *res = NULL;
    if (!seq) goto out;
    if (nrows < 0 || ncols < 1 || PySequence_Fast_GET_SIZE(seq) != ncols) {
        PyErr_SetString(PyExc_ValueError, "one target (or None) per column");
        goto out;
    }
    t = (target_t *)calloc((size_t)ncols, sizeof(target_t));
    views = (Py_buffer *)calloc((size_t)(3 * ncols), sizeof(Py_buffer));
    if (!t || !views) { PyErr_NoMemory(); goto out; }
    if (!have_p10) { PyErr_SetString(PyExc_RuntimeError, "set_pow10 not called"); goto out; }
    for (Py_ssize_t j = 0; j < ncols; j++) {
        PyObject *it = PySequence_Fast_GET_ITEM(seq, j);
        t[j].bad = -1;
        if (it == Py_None) continue;
        PyObject *arr, *darr, *iarr;
        Py_ssize_t off, stride, doff, dstride;
        int check, minmax;
        if (!PyArg_ParseTuple(it, "OnniOnnOi", &arr, &off, &stride, &check, &darr, &doff, &dstride, &iarr, &minmax))
            goto out;
        t[j].minmax = minmax;
        t[j].mn = INFINITY;
        t[j].mx = -INFINITY;
        t[j].out = target_buffer(arr, off, stride, nrows, &views[nviews]);
        if (!t[j].out) goto out;
        nviews++;
        t[j].stride = stride;
        t[j].check = check;
        if (darr != Py_None) {
            t[j].dec = target_buffer(darr, doff, dstride, nrows, &views[nviews]);
            if (!t[j].dec) goto out;
            nviews++;
            t[j].dstride = dstride;
        }
        if (iarr != Py_None) {
            t[j].ints = (long long *)target_buffer(iarr, 0, 1, nrows, &views[nviews]);
            if (!t[j].ints) goto out;
            nviews++;
        }
    }
    result_t r;
    Py_BEGIN_ALLOW_THREADS
    parse_settled((const char *)src.buf, src.len, nrows, ncols, t, &r);
    Py_END_ALLOW_THREADS
    PyObject *bad = PyTuple_New(ncols), *stats = PyTuple_New(ncols), *ext = PyTuple_New(ncols);
    if (!bad || !stats || !ext) { Py_XDECREF(bad); Py_XDECREF(stats); Py_XDECREF(ext); goto out; }
    for (Py_ssize_t j = 0; j < ncols; j++) {
        PyTuple_SET_ITEM(bad, j, PyLong_FromSsize_t(t[j].bad));
        PyTuple_SET_ITEM(ext, j, t[j].minmax ? Py_BuildValue("(dd)", t[j].mn, t[j].mx) : Py_NewRef(Py_None));
        PyObject *st = t[j].dec ? Py_BuildValue("(iiiii)", t[j].seen, t[j].sig, t[j].dmin, t[j].dmax,
                                                t[j].anyexp) : Py_NewRef(Py_None);
        PyTuple_SET_ITEM(stats, j, st);
    }
    res = Py_BuildValue("(innniNNN)", r.status, r.consumed, r.row, r.col, r.nonfinite, bad, stats, ext);
out:
    for (int i = 0; i < nviews; i++) PyBuffer_Release(&views[i]);
    free(views);
    free(t);
    Py_XDECREF(seq);
    PyBuffer_Release(&src);
    return res;
}

/* set_pow10(table, fixed): the correctly rounded powers of ten of precision.py (10^-340 .. 10^308)
 * and Python's 10.0 ** -d for d = 0 .. 400 (the quanta of fixed-point columns). */
static PyObject *set_pow10(PyObject *self, PyObject *args) {
    Py_buffer b, f;
    if (!PyArg_ParseTuple(args, "y*y*", &b, &f)) return NULL;
    if (b.len != (Py_ssize_t)sizeof P10 || f.len != (Py_ssize_t)sizeof FIXQ) {
        PyBuffer_Release(&b);
        PyBuffer_Release(&f);
        PyErr_SetString(PyExc_ValueError, "set_pow10: expected 649 and 401 float64 values");
        return NULL;
    }
    memcpy(P10, b.buf, sizeof P10);
    memcpy(FIXQ, f.buf, sizeof FIXQ);
    have_p10 = 1;
    PyBuffer_Release(&b);
    PyBuffer_Release(&f);
    Py_RETURN_NONE;
}

/* skip_lines(src, start, n) -> (end, found): the offset just past the n-th newline at or after
 * src[start] (or len(src) when the data hold fewer), and how many newlines were passed. Whole
 * 16-byte blocks are counted at once; the block holding the n-th newline is searched byte by byte. */
static PyObject *skip_lines(PyObject *self, PyObject *args) {
    Py_buffer src;
    Py_ssize_t start, n;
    if (!PyArg_ParseTuple(args, "y*nn", &src, &start, &n)) return NULL;
    if (start < 0 || start > src.len) {
        PyBuffer_Release(&src);
        PyErr_SetString(PyExc_ValueError, "start outside the data");
        return NULL;
    }
    const unsigned char *base = (const unsigned char *)src.buf;
    const unsigned char *p = base + start, *end = base + src.len;
    Py_ssize_t found = 0;
    Py_BEGIN_ALLOW_THREADS
#if HAVE_SIMD
    const __m128i nl = _mm_set1_epi8('\n');
    /* 4080-byte spans counted in byte lanes (255 steps cannot overflow them), summed by SAD; a
     * span holds at most 4080 newlines, so one is skipped whole only while more are needed */
    while (n - found > 4080 && end - p >= 4080) {
        __m128i acc = _mm_setzero_si128();
        for (int k = 0; k < 255; k++)
            acc = _mm_sub_epi8(acc, _mm_cmpeq_epi8(_mm_loadu_si128((const __m128i *)(p + 16 * k)), nl));
        __m128i sad = _mm_sad_epu8(acc, _mm_setzero_si128());
        found += _mm_cvtsi128_si32(sad) + _mm_extract_epi16(sad, 4);
        p += 4080;
    }
    while (found < n && end - p >= 16) {
        unsigned m = (unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(_mm_loadu_si128((const __m128i *)p), nl));
        int c = __builtin_popcount(m);
        if (found + c < n) { found += c; p += 16; continue; }
        while (found < n) {  /* the n-th newline is in this block */
            int k = __builtin_ctz(m);
            m &= m - 1;
            found++;
            if (found == n) { p += k + 1; break; }
        }
    }
#endif
    while (found < n && p < end) {
        const unsigned char *q = memchr(p, '\n', (size_t)(end - p));
        if (!q) { p = end; break; }
        p = q + 1;
        found++;
    }
    Py_END_ALLOW_THREADS
    Py_ssize_t at = (Py_ssize_t)(p - base);
    PyBuffer_Release(&src);
    return Py_BuildValue("nn", at, found);
}

static PyMethodDef methods[] = {
    {"skip_lines", skip_lines, METH_VARARGS, "skip_lines(src, start, n) -> (end, found)"},
    {"parse_block", parse_block, METH_VARARGS, "parse_block(src, out, nrows, ncols) -> (status, consumed, row, col)"},
    {"parse_columns", parse_columns, METH_VARARGS,
     "parse_columns(src, nrows, ncols, targets) -> (status, consumed, row, col, nonfinite, bad, stats, extremes)"},
    {"set_pow10", set_pow10, METH_VARARGS, "set_pow10(table, fixed): powers of ten used for quanta"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fastparse", "Fast numeric table parser.", -1, methods};

PyMODINIT_FUNC PyInit__fastparse(void) { return PyModule_Create(&module); }
