/* The buffer helpers _fekernel.c and _fesmall.c share: the caller's arrays, checked. */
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

#define LEN(b) ((b).view.len / (b).view.itemsize)
#define D(b) ((double *)(b).view.buf)
#define I(b) ((long long *)(b).view.buf)

#endif
