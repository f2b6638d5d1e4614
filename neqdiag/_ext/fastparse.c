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
 * printed digit, from the decade of its leading digit and the column's format, which it
 * reads, as precision.detect_digits does, from every token of the column (the most
 * significant digits any shows; one number of decimals and no exponent: fixed point).
 * The format is known only at the end of the column; to spare a second pass over the
 * quanta, the column's first SAMPLE_ROWS nonzero tokens give a provisional one (a printed 0
 * tells nothing of the format), from which the next quanta are written at once. A later token
 * that changes the format (rare: a moving wall's 0.5 0.25 listed first) makes the column's
 * quanta be written again at the end, from the values (requant_one). A caller that parses a
 * column in pieces does the same with requantize for a piece whose format is not the column's.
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

/* The rare paths below stay out of the token loop (noinline): inlined there, they slowed it by ~3 %. */
#define RARE __attribute__((noinline))

/* Parse one number starting at p (no leading blanks), ending before end.
 * On success store it in *val and return the pointer past it; NULL if not a number. */
RARE static const char *parse_number(const char *p, const char *end, double *val) {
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

#define P10_OFFSET 340    /* precision._OFFSET: P10[k] is the double nearest 10^(k - 340) */
#define P10_LEN 649
#define FIXQ_LEN 401
#define SAMPLE_ROWS 100   /* nonzero tokens that give a column's provisional format */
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
    int settled, qdigits;   /* a format is set (after SAMPLE_ROWS nonzero tokens, or at the end) */
    Py_ssize_t nsample;     /* nonzero tokens read so far, until settled */
    double qfixed;          /* >= 0: the quantum of a fixed-point column */
    Py_ssize_t bad;         /* first row failing the integer check, -1 if none */
    int seen, sig, dmin, dmax, anyexp;  /* printed form over every token of the column (fold_forms) */
    uint64_t forms;         /* the printed forms of the tokens read fast since the last fold (FORM) */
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

/* One token's printed form into its column's: significant digits, digits after the point, exponent. */
static inline void add_form(target_t *t, int sig, int dec, int exp) {
    if (!t->seen) {
        t->dmin = t->dmax = dec;
        t->seen = 1;
    } else {
        t->dmin = dec < t->dmin ? dec : t->dmin;
        t->dmax = dec > t->dmax ? dec : t->dmax;
    }
    t->sig = sig > t->sig ? sig : t->sig;
    t->anyexp |= exp;
}

/* The printed form of one token, as detect_digits' regular expression reads it:
 * [+-]? digits* (. digits*)? ([eE] [+-]? digits+)?, with at least one mantissa digit. */
RARE static int token_stats(const char *s, const char *e, target_t *t) {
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
    add_form(t, sig, dec, exp);
    return sig;
}

/* The printed form of a token as the fast number parsers saw it, as bits that a column ORs together
 * (one OR a token; fold_forms reads them): bit nf for its nf < 32 digits after the point, bit
 * 32 + sig for its sig < 31 significant digits (those of its mantissa m, whose leading zeros do not
 * count), bit 63 for an exponent. FORM_UNKNOWN (no bit) where they took the slow way: the caller then
 * reads the token with token_stats. The fast paths take 19 digits at most. */
#define FORM(sig, nf, exp) ((1ULL << (nf)) | (1ULL << (32 + (sig))) | ((uint64_t)(exp) << 63))
#define FORM_UNKNOWN 0ULL
#define FORM_NONZERO (0x7FFFFFFEULL << 32)  /* a significant digit: the token is not an exact zero */

/* The forms ORed into t->forms since the last fold, into its statistics. */
static void fold_forms(target_t *t) {
    uint64_t f = t->forms;
    uint32_t dm = (uint32_t)f, sm = (uint32_t)(f >> 32) & 0x7FFFFFFFu;
    if (!dm) return;  /* no token read fast (every form has a decimals bit and a digits bit) */
    add_form(t, 31 - __builtin_clz(sm), __builtin_ctz(dm), (int)(f >> 63));  /* the most digits, fewest decimals */
    int dmax = 31 - __builtin_clz(dm);
    t->dmax = dmax > t->dmax ? dmax : t->dmax;
    t->forms = 0;
}

/* The value m 10^ex (m <= 2^53, |ex| <= 22: one correctly rounded operation) and, if asked, the
 * decade index of its leading digit and the printed form (nf digits after the point, an exponent
 * or not); shared by the scalar and the SIMD token parsers. */
static inline void fast_value(uint64_t m, int ex, int neg, int nf, int has_exp, double *val, double *dec,
                              uint64_t *form, int want_dec) {
    double d = (double)m;  /* exact: m <= 2^53 */
    d = ex < 0 ? d / POW10[-ex] : d * POW10[ex];
    *val = neg ? -d : d;
    if (!want_dec) return;
    if (m == 0) {
        *dec = NAN;
        *form = FORM(0, nf, has_exp);
        return;
    }
    int k = ndigits(m);
    *form = FORM(k, nf, has_exp);
    /* up to 15 digits the double lies in the decade of its text (the gap to the next power of ten,
     * >= 1e-15 relative, is wider than the rounding); else ask the value */
    *dec = k <= 15 ? (double)(k - 1 + ex + P10_OFFSET) : decade_of_value(*val);
}

/* One number at p, which the caller knows is followed, at the latest, by a newline before
 * end. Returns the pointer past it (NULL: not a number); if asked, *dec gets its decade index and
 * *form its printed form. */
static inline const char *number(const char *p, const char *end, double *val, double *dec, uint64_t *form,
                                 int want_dec) {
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
    int nd = nint + nfrac, ex = 0, has_exp = 0;
    if (nd == 0 || nd > 19) goto slow;  /* 19 digits always fit 64 bits */
    if (*p == 'e' || *p == 'E') {
        has_exp = 1;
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
    fast_value(m, ex, neg, nfrac, has_exp, val, dec, form, want_dec);
    return p;
slow:
    p = parse_number(s, end, val);
    if (p && want_dec) {
        *dec = decade_of_value(*val);
        *form = FORM_UNKNOWN;
    }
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
static inline const char *number_simd(const char *p, double *val, double *dec, uint64_t *form, int want_dec) {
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
    fast_value(m, ex, neg, nf, me != 0, val, dec, form, want_dec);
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

/* The format of a quantum column from the printed form of its tokens so far (precision.fmt_from_stats'
 * rule); returns whether it differs from the one set before. */
static int set_format(target_t *tg) {
    fold_forms(tg);
    double qfixed;
    int qdigits;
    if (tg->seen && !tg->anyexp && tg->dmin == tg->dmax && tg->dmin > 0) {
        qfixed = tg->dmin < FIXQ_LEN ? FIXQ[tg->dmin] : 0.0;
        qdigits = tg->dmin;
    } else {
        qfixed = -1;
        qdigits = tg->sig > 1 ? tg->sig : 1;
    }
    int changed = !tg->settled || qfixed != tg->qfixed || qdigits != tg->qdigits;
    tg->qfixed = qfixed;
    tg->qdigits = qdigits;
    tg->settled = 1;
    return changed;
}

/* The decades stored in the first nrows rows become quanta of the format read so far; the next
 * values are written as quanta. */
RARE static void settle_one(target_t *tg, Py_ssize_t nrows) {
    set_format(tg);
    double *q = tg->dec;
    Py_ssize_t st = tg->dstride;
    for (Py_ssize_t i = 0; i < nrows; i++) q[i * st] = quantum_of(tg, q[i * st]);
}

/* The quanta of the first nrows rows written again in the format set, from the values: the decade
 * of a value is that of its text (fast_value), so they are those the text would have given. */
static void requant_one(target_t *tg, Py_ssize_t nrows) {
    double *q = tg->dec;
    const double *v = tg->out;
    Py_ssize_t qs = tg->dstride, vs = tg->stride;
    for (Py_ssize_t i = 0; i < nrows; i++) q[i * qs] = quantum_of(tg, decade_of_value(v[i * vs]));
}

/* The end of a block: every quantum column in the format of all its tokens. */
static void settle(target_t *t, Py_ssize_t ncols, Py_ssize_t nrows) {
    for (Py_ssize_t j = 0; j < ncols; j++) {
        target_t *tg = &t[j];
        if (!tg->dec) continue;
        if (!tg->settled) settle_one(tg, nrows);  /* fewer nonzero tokens than SAMPLE_ROWS */
        else if (set_format(tg)) requant_one(tg, nrows);  /* a later token changed the format */
    }
}

/* One parsed value (from the token [s, e), of printed form ``form``) into its target. */
static inline void store(target_t *tg, result_t *r, Py_ssize_t row, double v, double d, uint64_t form, const char *s,
                         const char *e) {
    if (!isfinite(v)) r->nonfinite = 1;
    tg->out[row * tg->stride] = v;
    if (tg->dec) {
        int nonzero;
        if (form != FORM_UNKNOWN) {
            tg->forms |= form;
            nonzero = (form & FORM_NONZERO) != 0;
        } else {
            nonzero = token_stats(s, e, tg) > 0;
        }
        if (tg->settled) tg->dec[row * tg->dstride] = quantum_of(tg, d);
        else {
            tg->dec[row * tg->dstride] = d;  /* its decade, until the provisional format is set */
            if (nonzero && ++tg->nsample == SAMPLE_ROWS) settle_one(tg, row + 1);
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
            uint64_t form = FORM_UNKNOWN;
            const char *s = p, *q = NULL;
#if HAVE_SIMD
            if (p >= simd_lo && p <= simd_hi) q = number_simd(p, &v, &d, &form, tg->dec != NULL);
#endif
            p = q ? q : number(p, lim, &v, &d, &form, tg->dec != NULL);
            if (!p) { r->status = 3; goto done; }
            store(tg, r, row, v, d, form, s, p);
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
    if (!r->status) settle(t, ncols, nrows);  /* the quanta, in the whole column's format */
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
        if (t[j].dec) fold_forms(&t[j]);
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

/* requantize(values, voffset, vstride, q, qoffset, qstride, nrows, stats): the quanta
 * q.flat[qoffset + i * qstride], i < nrows, of the values values.flat[voffset + i * vstride] in the
 * format that stats (seen, significant digits, fewest / most decimals, exponent) give, as
 * parse_columns writes them for a column of those statistics: for the rows of a piece parsed
 * alone whose format is not that of its whole column (the statistics of all its pieces, merged). */
static PyObject *requantize(PyObject *self, PyObject *args) {
    PyObject *varr, *qarr;
    Py_ssize_t voff, vstride, qoff, qstride, nrows;
    target_t t;
    memset(&t, 0, sizeof t);
    if (!PyArg_ParseTuple(args, "OnnOnnn(iiiii)", &varr, &voff, &vstride, &qarr, &qoff, &qstride, &nrows, &t.seen,
                          &t.sig, &t.dmin, &t.dmax, &t.anyexp))
        return NULL;
    if (!have_p10) { PyErr_SetString(PyExc_RuntimeError, "set_pow10 not called"); return NULL; }
    if (nrows < 0) { PyErr_SetString(PyExc_ValueError, "nrows < 0"); return NULL; }
    Py_buffer vview, qview;
    t.out = target_buffer(varr, voff, vstride, nrows, &vview);
    if (!t.out) return NULL;
    t.dec = target_buffer(qarr, qoff, qstride, nrows, &qview);
    if (!t.dec) { PyBuffer_Release(&vview); return NULL; }
    t.stride = vstride;
    t.dstride = qstride;
    Py_BEGIN_ALLOW_THREADS
    set_format(&t);
    requant_one(&t, nrows);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&qview);
    PyBuffer_Release(&vview);
    Py_RETURN_NONE;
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
    {"requantize", requantize, METH_VARARGS,
     "requantize(values, voffset, vstride, q, qoffset, qstride, nrows, stats): the quanta of values in a format"},
    {"set_pow10", set_pow10, METH_VARARGS, "set_pow10(table, fixed): powers of ten used for quanta"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fastparse", "Fast numeric table parser.", -1, methods};

PyMODINIT_FUNC PyInit__fastparse(void) { return PyModule_Create(&module); }
