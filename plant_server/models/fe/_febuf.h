/* The helpers _fekernel.c, _fesmall.c and _femulti.c share: the caller's arrays, checked, and the
 * small systems' elimination. */
#ifndef FEBUF_H
#define FEBUF_H
#define PY_SSIZE_T_CLEAN
#include <Python.h>

typedef struct {
    Py_buffer view;
    int held;
} Buf;

/* A C-contiguous buffer of the caller's, writable when asked: fmt 'd' float64, 'q' int64, '?' bool. */
static inline int get_buf(PyObject *obj, Buf *b, const char *fmt, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, flags) != 0) return -1;
    b->held = 1;
    const char *f = b->view.format;
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    int same, size = fmt[0] == '?' ? 1 : 8;
    if (fmt[0] == 'd') same = f[0] == 'd';
    else if (fmt[0] == '?') same = f[0] == '?';
    else same = f[0] == 'q' || f[0] == 'l'; /* int64 is 'l' on LP64 */
    if (b->view.itemsize != size || !same || f[1] != 0) {
        PyErr_Format(PyExc_TypeError, "%s: a C-contiguous %s array is needed", name,
                     fmt[0] == 'd' ? "float64" : (fmt[0] == '?' ? "bool" : "int64"));
        return -1;
    }
    return 0;
}

static inline void release(Buf *bufs, int n) {
    for (int i = 0; i < n; i++)
        if (bufs[i].held) PyBuffer_Release(&bufs[i].view);
}

/* The caller's arrays o[0..n) into b (fmts[i]: 'd' | 'q' | '?'), b[i] writable where bit i of
 * `writable` is set (WRITABLE_FROM(k): index k and after); -1 with every one released and the
 * error set when one is not what it must be. */
static inline int get_bufs(PyObject **o, Buf *b, int n, const char *fmts, const char *const *names,
                           unsigned long long writable) {
    for (int i = 0; i < n; i++) b[i].held = 0;
    for (int i = 0; i < n; i++) {
        if (get_buf(o[i], &b[i], (char[]){fmts[i], 0}, (int)((writable >> i) & 1u), names[i]) != 0) {
            release(b, n);
            return -1;
        }
    }
    return 0;
}

#define WRITABLE_FROM(k) (~0ULL << (k))

#define LEN(b) ((b).view.len / (b).view.itemsize)
#define D(b) ((double *)(b).view.buf)
#define I(b) ((long long *)(b).view.buf)

/* Partial-pivoting Gaussian elimination, as LAPACK's gesv (numpy's solve) does it (_fesmall.c,
 * _femulti.c). */
/* Solve the augmented N x (N + 1) system in place (row stride N + 1); the answer in column N. */
static inline int gauss(double *A, Py_ssize_t N) {
    const Py_ssize_t w = N + 1;
    for (Py_ssize_t k = 0; k < N; k++) {
        Py_ssize_t p = k;
        double best = A[k * w + k] < 0 ? -A[k * w + k] : A[k * w + k];
        for (Py_ssize_t i = k + 1; i < N; i++) {
            double v = A[i * w + k] < 0 ? -A[i * w + k] : A[i * w + k];
            if (v > best) { best = v; p = i; }
        }
        if (best == 0.0) return -1;
        if (p != k)
            for (Py_ssize_t j = k; j < w; j++) { double t = A[k * w + j]; A[k * w + j] = A[p * w + j]; A[p * w + j] = t; }
        const double inv = 1.0 / A[k * w + k];
        for (Py_ssize_t i = k + 1; i < N; i++) {
            double f = A[i * w + k] * inv;
            if (f == 0.0) continue;
            for (Py_ssize_t j = k + 1; j < w; j++) A[i * w + j] -= f * A[k * w + j];
        }
    }
    for (Py_ssize_t i = N - 1; i >= 0; i--) {
        double s = A[i * w + N];
        for (Py_ssize_t j = i + 1; j < N; j++) s -= A[i * w + j] * A[j * w + N];
        A[i * w + N] = s / A[i * w + i];
    }
    return 0;
}

#endif
