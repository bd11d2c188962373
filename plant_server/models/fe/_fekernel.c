/* The FE catenary's per-step linear algebra, compiled: models/fe/kernel.py's twin.
 *
 * One Newmark step of the catenary is, apart from the small contact/dropper system that stays
 * in Python (models/fe/step.py):
 *
 *   predict: b = M wm + K wk  (wm, wk: the Newmark combinations of u, v, a; C = alpha M + beta K)
 *            [u0 G] = S^-1 [b g]    (S = U^T U, banded Cholesky, g: the contact point's weights)
 *   update:  u1 = u0 + F G + Z[:, s] c;  a1 = a0 (u1 - u) - a2 v - a3 a;  v1 = v + w0 a + w1 a1
 *
 * Why C: LAPACK's pbtrs is column oriented and divides on its critical path; the substitution
 * below is row oriented with the diagonal's reciprocals precomputed, so one row waits for the
 * previous one by one multiply-add and one multiply, and the two right-hand sides share each
 * pass, fused with the matrix-vector products (M, K and the factor in band storage). No
 * allocation, no state: every array is the caller's (the buffer protocol; numpy is not needed
 * to build this file). Rounding differs from the LAPACK path in the last bits only
 * (tests/plant_server/models/fe/test_fe_kernel.py holds the two to each other).
 */

#include "_febuf.h"


/* Tiny relative to the largest |G| of a pass: below it the rest of a pass is left at 0. G = S^-1 g
 * decays exponentially away from the contact point (S is dominated by a0 M at a Newmark step), a
 * factor 1e-30 below its peak within a few metres: the truncated tail is far below rounding. */
#define G_TAIL 1e-30

/* G = S^-1 g on the rows where it is not negligible: g is 0 above its first dof, so is the
 * forward pass; both passes stop where |G| has fallen G_TAIL below its peak for bw rows. win:
 * the rows where y was not 0 last call (zeroed first), then this call's. predict's second
 * right-hand side, and response's for every other contact point (several pantographs). */
static void contact_response(const double *wb, const double *rd, Py_ssize_t n, int bw, const long long *gi,
                             const double *gv, Py_ssize_t ng, double *y, long long *win) {
    const Py_ssize_t width = bw + 1;
    for (long long j = win[0]; j < win[1]; j++) y[j] = 0.0;
    Py_ssize_t g0 = n, g1 = 0;
    for (Py_ssize_t i = 0; i < ng; i++) {
        y[gi[i]] += gv[i];
        if (gi[i] < g0) g0 = gi[i];
        if (gi[i] > g1) g1 = gi[i];
    }
    double peak = 0.0;
    Py_ssize_t end = n, quiet = 0;
    for (Py_ssize_t i = g0; i < n; i++) {
        const double *wr = wb + i * width;
        int lo = (i - g0) < bw ? (int)(i - g0) : bw;
        double sy = y[i];
        for (int k = lo; k >= 1; k--) sy -= wr[bw - k] * y[i - k];
        y[i] = sy;
        double m = sy < 0 ? -sy : sy;
        if (m > peak) peak = m;
        quiet = (i > g1 && m <= G_TAIL * peak) ? quiet + 1 : 0;
        if (quiet > bw) { end = i + 1; break; }
    }
    Py_ssize_t start = 0;
    int cut = 0;
    peak = 0.0;
    quiet = 0;
    for (Py_ssize_t i = end - 1; i >= 0; i--) {
        int hi = (end - 1 - i) < bw ? (int)(end - 1 - i) : bw;
        double sy = i >= g0 ? y[i] * rd[i] : 0.0;
        for (int k = hi; k >= 1; k--) sy -= wb[(i + k) * width + (bw - k)] * y[i + k];
        y[i] = sy;
        double m = sy < 0 ? -sy : sy;
        if (m > peak) peak = m;
        quiet = (i < g0 && m <= G_TAIL * peak) ? quiet + 1 : 0;
        if (quiet > bw) { start = i; cut = 1; break; }
    }
    for (Py_ssize_t j = start; cut && j < start + bw + 1 && j < g0; j++) y[j] = 0.0; /* the quiet rows */
    win[0] = start;
    win[1] = end;
}

/* predict(m_band, w_band, rdiag, wk_scale, cm0, cm1, cm2, ck0, ck1, ck2, u, v, a, gi, gv, u0, G, wm, wk, win)
 * With K = (S - sM M) / sK (S = sK K + sM M), b = M wm + K wk gives S^-1 b = S^-1 M (wm - sM/sK wk)
 * + wk / sK: one band product with M, no product with K. wk_scale = (1 / sK, sM / sK).
 * m_band: (n, bw + 1), row j = M[j - bw .. j, j] (LAPACK's upper band column j); w_band: the same
 * for W = D^-1 U (U: the upper banded Cholesky factor of S, D = diag U, unit diagonal); rdiag =
 * 1 / U[i, i]^2. gi (int64), gv: the contact point's dofs and weights (up to 8). u0, G: outputs;
 * wm, wk: work (n); win (int64, 2): the rows where G was not 0 last call (kept by the caller). */
static PyObject *predict(PyObject *self, PyObject *args) {
    PyObject *o[13], *scale;
    double cm0, cm1, cm2, ck0, ck1, ck2;
    if (!PyArg_ParseTuple(args, "OOOOddddddOOOOOOOOOO", &o[0], &o[1], &o[2], &scale, &cm0, &cm1, &cm2, &ck0,
                          &ck1, &ck2, &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12]))
        return NULL;
    enum { MB, WB, RD, U, V, A, GI, GV, U0, G, WM, WK, WIN, NB };
    static const char *names[NB] = {"m_band", "w_band", "rdiag", "u", "v", "a", "gi", "gv", "u0", "G", "wm", "wk",
                                    "win"};
    static const char fmts[NB] = {'d', 'd', 'd', 'd', 'd', 'd', 'q', 'd', 'd', 'd', 'd', 'd', 'q'};
    double inv_sk, sm_sk;
    if (!PyArg_ParseTuple(scale, "dd", &inv_sk, &sm_sk)) return NULL;
    Buf b[NB];
    if (get_bufs(o, b, NB, fmts, names, WRITABLE_FROM(U0)) != 0) return NULL;
    Py_ssize_t n = LEN(b[U]), ng = LEN(b[GI]);
    Py_ssize_t width = n ? LEN(b[WB]) / n : 0;
    int ok = n > 0 && width >= 1 && width * n == LEN(b[WB]) && LEN(b[MB]) == LEN(b[WB]) && LEN(b[RD]) == n &&
             LEN(b[V]) == n && LEN(b[A]) == n && LEN(b[U0]) == n && LEN(b[G]) == n && LEN(b[WM]) == n &&
             LEN(b[WK]) == n && LEN(b[GV]) == ng && ng >= 1 && ng <= 8 && LEN(b[WIN]) == 2;
    const long long *gi = I(b[GI]);
    long long *win = I(b[WIN]);
    for (Py_ssize_t i = 0; ok && i < ng; i++) ok = gi[i] >= 0 && gi[i] < n;
    ok = ok && win[0] >= 0 && win[0] <= win[1] && win[1] <= n;
    if (!ok) {
        release(b, NB);
        PyErr_SetString(PyExc_ValueError, "predict: array sizes or contact dofs do not agree");
        return NULL;
    }
    const double *mb = D(b[MB]), *wb = D(b[WB]), *rd = D(b[RD]);
    const double *u = D(b[U]), *v = D(b[V]), *a = D(b[A]), *gv = D(b[GV]);
    double *x = D(b[U0]), *y = D(b[G]), *wm = D(b[WM]), *wk = D(b[WK]);
    const int bw = (int)width - 1;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < n; j++) {
        double k = ck0 * u[j] + ck1 * v[j] + ck2 * a[j];
        wk[j] = k;
        wm[j] = cm0 * u[j] + cm1 * v[j] + cm2 * a[j] - sm_sk * k;
    }
    /* b = M wm row by row (the band's column i and, by symmetry, row i), then row i of W^T z = b:
     * z_i = b_i - sum_k W[i-k, i] z_{i-k}: a row waits for the one before by one multiply-subtract. */
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *mr = mb + i * width, *wr = wb + i * width;
        int lo = i < bw ? (int)i : bw;
        int hi = (n - 1 - i) < bw ? (int)(n - 1 - i) : bw;
        double s = mr[bw] * wm[i];
        for (int k = 1; k <= lo; k++) s += mr[bw - k] * wm[i - k];
        for (int k = 1; k <= hi; k++) s += mb[(i + k) * width + (bw - k)] * wm[i + k]; /* M[i, i+k] */
        for (int k = lo; k >= 1; k--) s -= wr[bw - k] * x[i - k];
        x[i] = s;
    }
    for (Py_ssize_t i = n - 1; i >= 0; i--) { /* D^-2, then W z = w from the last row */
        int hi = (n - 1 - i) < bw ? (int)(n - 1 - i) : bw;
        double sx = x[i] * rd[i];
        for (int k = hi; k >= 1; k--) sx -= wb[(i + k) * width + (bw - k)] * x[i + k];
        x[i] = sx;
    }
    for (Py_ssize_t j = 0; j < n; j++) x[j] += inv_sk * wk[j];
    contact_response(wb, rd, n, bw, gi, gv, ng, y, win);
    Py_END_ALLOW_THREADS
    release(b, NB);
    Py_RETURN_NONE;
}

/* response(w_band, rdiag, gi, gv, G, win): G = S^-1 g for one more contact point (gi, gv), with
 * the factor predict uses; win (int64, 2) is this G's own window (kept by the caller). */
static PyObject *response(PyObject *self, PyObject *args) {
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5])) return NULL;
    enum { WB, RD, GI, GV, G, WIN, NB };
    static const char *names[NB] = {"w_band", "rdiag", "gi", "gv", "G", "win"};
    static const char fmts[NB] = {'d', 'd', 'q', 'd', 'd', 'q'};
    Buf b[NB];
    if (get_bufs(o, b, NB, fmts, names, WRITABLE_FROM(G)) != 0) return NULL;
    Py_ssize_t n = LEN(b[RD]), ng = LEN(b[GI]);
    Py_ssize_t width = n ? LEN(b[WB]) / n : 0;
    int ok = n > 0 && width >= 1 && width * n == LEN(b[WB]) && LEN(b[G]) == n && LEN(b[GV]) == ng && ng >= 1 &&
             ng <= 8 && LEN(b[WIN]) == 2;
    const long long *gi = I(b[GI]);
    long long *win = I(b[WIN]);
    for (Py_ssize_t i = 0; ok && i < ng; i++) ok = gi[i] >= 0 && gi[i] < n;
    ok = ok && win[0] >= 0 && win[0] <= win[1] && win[1] <= n;
    if (!ok) {
        release(b, NB);
        PyErr_SetString(PyExc_ValueError, "response: array sizes or contact dofs do not agree");
        return NULL;
    }
    const double *wb = D(b[WB]), *rd = D(b[RD]), *gv = D(b[GV]);
    double *y = D(b[G]);
    Py_BEGIN_ALLOW_THREADS
    contact_response(wb, rd, n, (int)width - 1, gi, gv, ng, y, win);
    Py_END_ALLOW_THREADS
    release(b, NB);
    Py_RETURN_NONE;
}

/* update(u, v, a, u0, G, F, Zt, s, c, a0, a2, a3, w0, w1, work): u, v, a advanced in place.
 * Zt: (nd, n) C-contiguous, (S^-1 B)^T; s: int64 slack droppers, c: their corrections; work: (n). */
static PyObject *update(PyObject *self, PyObject *args) {
    PyObject *o[9];
    double F, a0, a2, a3, w0, w1;
    if (!PyArg_ParseTuple(args, "OOOOOdOOOdddddO", &o[0], &o[1], &o[2], &o[3], &o[4], &F, &o[5], &o[6], &o[7],
                          &a0, &a2, &a3, &w0, &w1, &o[8]))
        return NULL;
    enum { U, V, A, U0, G, Z, S, C, W, NB };
    static const char *names[NB] = {"u", "v", "a", "u0", "G", "Zt", "s", "c", "work"};
    static const char fmts[NB] = {'d', 'd', 'd', 'd', 'd', 'd', 'q', 'd', 'd'};
    Buf b[NB];
    if (get_bufs(o, b, NB, fmts, names, ((1ULL << (A + 1)) - 1) | (1ULL << W)) != 0) return NULL;
    Py_ssize_t n = LEN(b[U]), ns = LEN(b[S]);
    Py_ssize_t nd = n ? LEN(b[Z]) / n : 0;
    if (LEN(b[V]) != n || LEN(b[A]) != n || LEN(b[U0]) != n || LEN(b[G]) != n || LEN(b[C]) != ns || LEN(b[W]) != n ||
        nd * n != LEN(b[Z])) {
        release(b, NB);
        PyErr_SetString(PyExc_ValueError, "update: array sizes do not agree");
        return NULL;
    }
    const long long *s = I(b[S]);
    for (Py_ssize_t j = 0; j < ns; j++) {
        if (s[j] < 0 || s[j] >= nd) {
            release(b, NB);
            PyErr_SetString(PyExc_ValueError, "update: a dropper index is out of range");
            return NULL;
        }
    }
    double *u = D(b[U]), *v = D(b[V]), *a = D(b[A]), *w = D(b[W]);
    const double *u0 = D(b[U0]), *g = D(b[G]), *zt = D(b[Z]), *c = D(b[C]);
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) w[i] = u0[i] + F * g[i];
    for (Py_ssize_t j = 0; j < ns; j++) { /* a slack dropper's correction: one row of Z^T */
        const double *zr = zt + s[j] * n;
        double cj = c[j];
        for (Py_ssize_t i = 0; i < n; i++) w[i] += zr[i] * cj;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        double u1 = w[i];
        double a1 = a0 * (u1 - u[i]) - a2 * v[i] - a3 * a[i];
        v[i] = v[i] + w0 * a[i] + w1 * a1;
        a[i] = a1;
        u[i] = u1;
    }
    Py_END_ALLOW_THREADS
    release(b, NB);
    Py_RETURN_NONE;
}

PyObject *fe_small(PyObject *self, PyObject *args); /* _fesmall.c */
PyObject *fe_multi(PyObject *self, PyObject *args); /* _femulti.c */

static PyMethodDef methods[] = {
    {"predict", predict, METH_VARARGS, "b = M wm + K wk; [u0 G] = S^-1 [b g] (models/fe/kernel.py)"},
    {"response", response, METH_VARARGS, "G = S^-1 g for one more contact point (several pantographs)"},
    {"update", update, METH_VARARGS, "u, v, a advanced in place from u0 + F G + Z[:, s] c"},
    {"small", fe_small, METH_VARARGS, "the contact/dropper/stop system, active sets iterated (_fesmall.c)"},
    {"multi", fe_multi, METH_VARARGS, "the same for several pantographs on one catenary (_femulti.c)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fekernel",
                                    "The FE catenary's per-step linear algebra (models/fe/kernel.py)", -1, methods};

PyMODINIT_FUNC PyInit__fekernel(void) { return PyModule_Create(&module); }
