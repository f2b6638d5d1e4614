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
 * Numbers are converted exactly: a decimal mantissa of at most 15 digits times
 * a power of ten of at most 22 is one correctly rounded IEEE operation (Clinger's
 * fast path); every other token goes to strtod, which rounds correctly too.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include <string.h>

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

static PyObject *parse_block(PyObject *self, PyObject *args) {
    Py_buffer src, out;
    Py_ssize_t nrows, ncols;
    if (!PyArg_ParseTuple(args, "y*w*nn", &src, &out, &nrows, &ncols)) return NULL;
    if (out.len < (Py_ssize_t)sizeof(double) * nrows * ncols) {
        PyBuffer_Release(&src); PyBuffer_Release(&out);
        PyErr_SetString(PyExc_ValueError, "output buffer too small");
        return NULL;
    }
    const char *p = (const char *)src.buf, *end = p + src.len;
    double *dst = (double *)out.buf;
    int status = 0;
    Py_ssize_t row = 0, col = 0;
    Py_BEGIN_ALLOW_THREADS
    for (row = 0; row < nrows; row++) {
        if (p >= end) { status = 4; break; }
        for (col = 0;; ) {
            while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) p++;
            if (p >= end || *p == '\n') break;
            if (col >= ncols) { status = 2; break; }
            double v;
            const char *q = parse_number(p, end, &v);
            if (!q) { status = 3; break; }
            dst[row * ncols + col] = v;
            col++;
            p = q;
        }
        if (status) break;
        if (col < ncols) { status = 1; break; }
        if (p < end) p++;  /* the newline */
        else if (row + 1 < nrows) { row++; status = 4; break; }
    }
    Py_END_ALLOW_THREADS
    Py_ssize_t consumed = (Py_ssize_t)(p - (const char *)src.buf);
    PyBuffer_Release(&src);
    PyBuffer_Release(&out);
    return Py_BuildValue("innn", status, consumed, row, col);
}

static PyMethodDef methods[] = {
    {"parse_block", parse_block, METH_VARARGS, "parse_block(src, out, nrows, ncols) -> (status, consumed, row, col)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fastparse", "Fast numeric table parser.", -1, methods};

PyMODINIT_FUNC PyInit__fastparse(void) { return PyModule_Create(&module); }
