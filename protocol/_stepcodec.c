/* The per-step codec, compiled: protocol/step_codec.py's pack_step and unpack_step in C.
 *
 * Same contract, same bytes, same verdicts as the Python twin there (tests/protocol/
 * test_step_codec.py holds both to msgpack and to each other). No I/O, no state: one call per
 * message instead of the ~15 Python operations of encode + the vector rule, or of
 * msgpack.unpackb + the structure checks + the vector rule. Anything unusual returns None and
 * the caller takes the full path, which gives the verdict and the diagnosis.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

static PyTypeObject *step_type = NULL; /* protocol.messages.Step, handed over by bind() */

/* --- packing: msgpack's own choices for [code, k, float64 ...] ------------------------- */

static char *put_be(char *p, uint64_t v, int nbytes) {
    for (int i = nbytes - 1; i >= 0; i--) {
        p[i] = (char)(v & 0xff);
        v >>= 8;
    }
    return p + nbytes;
}

static char *put_uint(char *p, uint64_t v) {  /* msgpack's smallest form of a non-negative int */
    if (v < 0x80) { *p++ = (char)v; return p; }
    if (v <= 0xff) { *p++ = (char)0xcc; return put_be(p, v, 1); }
    if (v <= 0xffff) { *p++ = (char)0xcd; return put_be(p, v, 2); }
    if (v <= 0xffffffffULL) { *p++ = (char)0xce; return put_be(p, v, 4); }
    *p++ = (char)0xcf;
    return put_be(p, v, 8);
}

static char *put_array_header(char *p, Py_ssize_t n) {
    if (n < 16) { *p++ = (char)(0x90 | n); return p; }
    if (n <= 0xffff) { *p++ = (char)0xdc; return put_be(p, (uint64_t)n, 2); }
    *p++ = (char)0xdd;
    return put_be(p, (uint64_t)n, 4);
}

/* float(v) as Python computes it; -1 with no error set when v is no number we take here. */
static int as_double(PyObject *v, double *out) {
    if (PyFloat_CheckExact(v)) { *out = PyFloat_AS_DOUBLE(v); return 0; }
    PyObject *f = PyNumber_Float(v);
    if (f == NULL) { PyErr_Clear(); return -1; }
    *out = PyFloat_AS_DOUBLE(f);
    Py_DECREF(f);
    return 0;
}

static PyObject *pack_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "pack_step(code, k, values, n)");
        return NULL;
    }
    /* code and k are exact ints (not bool, not float), as the twin requires: outside that the
       full path answers */
    if (!PyLong_CheckExact(args[0])) Py_RETURN_NONE;
    long code = PyLong_AsLong(args[0]);
    Py_ssize_t n = PyLong_AsSsize_t(args[3]);
    if ((code == -1 || n == -1) && PyErr_Occurred()) return NULL;
    PyObject *k = args[1];
    if (!PyLong_CheckExact(k) || code < 0 || code > 0x7f) Py_RETURN_NONE;
    int overflow = 0;
    long long kv = PyLong_AsLongLongAndOverflow(k, &overflow);
    if (overflow || kv < 0) Py_RETURN_NONE;  /* a step index is 0 or more and fits 63 bits */
    Py_ssize_t given = PyObject_Length(args[2]);  /* a sequence with a length, as the twin wants */
    if (given < 0) { PyErr_Clear(); Py_RETURN_NONE; }
    if (given != n) Py_RETURN_NONE;
    PyObject *seq = PySequence_Fast(args[2], "values");
    if (seq == NULL) { PyErr_Clear(); Py_RETURN_NONE; }
    Py_ssize_t len = PySequence_Fast_GET_SIZE(seq);
    if (len != n) { Py_DECREF(seq); Py_RETURN_NONE; }
    /* 5 (array header) + 1 (code) + 9 (k) + 9 per value */
    PyObject *out = PyBytes_FromStringAndSize(NULL, 15 + 9 * len);
    if (out == NULL) { Py_DECREF(seq); return NULL; }
    char *start = PyBytes_AS_STRING(out), *p = start;
    p = put_array_header(p, len + 2);
    *p++ = (char)code;
    p = put_uint(p, (uint64_t)kv);
    for (Py_ssize_t i = 0; i < len; i++) {
        PyObject *item = PySequence_Fast_GET_ITEM(seq, i);
        double d;
        int bad;
        if (PyFloat_CheckExact(item)) {  /* the hot path's case: no Python code runs */
            d = PyFloat_AS_DOUBLE(item);
            bad = !isfinite(d);
        } else {  /* a list's items are borrowed and __float__ may change the list: hold the
                     item while converting it, then check the list still has the length packed */
            Py_INCREF(item);
            bad = as_double(item, &d) < 0 || !isfinite(d);
            Py_DECREF(item);
            bad = bad || PySequence_Fast_GET_SIZE(seq) != len;
        }
        if (bad) {
            Py_DECREF(seq);
            Py_DECREF(out);
            Py_RETURN_NONE;
        }
        uint64_t bits;
        memcpy(&bits, &d, 8);
        *p++ = (char)0xcb;
        p = put_be(p, bits, 8);
    }
    Py_DECREF(seq);
    if (_PyBytes_Resize(&out, p - start) < 0) return NULL;
    return out;
}

/* --- unpacking: only what msgpack.unpackb reads as [code, k >= 0, float, ...] ----------- */

typedef struct { const unsigned char *p, *end; } reader;

static int take(reader *r, Py_ssize_t n, const unsigned char **at) {
    if (r->end - r->p < n) return -1;
    *at = r->p;
    r->p += n;
    return 0;
}

static uint64_t get_be(const unsigned char *p, int nbytes) {
    uint64_t v = 0;
    for (int i = 0; i < nbytes; i++) v = (v << 8) | p[i];
    return v;
}

/* Any msgpack int; sets *neg when it is below zero (its value is then not needed here). */
static int read_int(reader *r, uint64_t *v, int *neg) {
    const unsigned char *b;
    if (take(r, 1, &b) < 0) return -1;
    unsigned char t = b[0];
    *neg = 0;
    if (t < 0x80) { *v = t; return 0; }
    if (t >= 0xe0) { *neg = 1; return 0; }
    int sizes[] = {1, 2, 4, 8};
    if (t >= 0xcc && t <= 0xcf) {
        int nb = sizes[t - 0xcc];
        if (take(r, nb, &b) < 0) return -1;
        *v = get_be(b, nb);
        return 0;
    }
    if (t >= 0xd0 && t <= 0xd3) {
        int nb = sizes[t - 0xd0];
        if (take(r, nb, &b) < 0) return -1;
        uint64_t raw = get_be(b, nb);
        *neg = (raw >> (8 * nb - 1)) & 1;
        *v = raw;
        return 0;
    }
    return -1;
}

static int read_float(reader *r, double *d) {
    const unsigned char *b;
    if (take(r, 1, &b) < 0) return -1;
    if (b[0] == 0xcb) {
        if (take(r, 8, &b) < 0) return -1;
        uint64_t bits = get_be(b, 8);
        memcpy(d, &bits, 8);
        return 0;
    }
    if (b[0] == 0xca) {
        if (take(r, 4, &b) < 0) return -1;
        uint32_t bits = (uint32_t)get_be(b, 4);
        float f;
        memcpy(&f, &bits, 4);
        *d = (double)f;
        return 0;
    }
    return -1;
}

static PyObject *unpack_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "unpack_step(payload, code, n)");
        return NULL;
    }
    if (step_type == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "protocol._stepcodec: bind(Step) first");
        return NULL;
    }
    Py_buffer view;
    if (!PyLong_CheckExact(args[1])) Py_RETURN_NONE;  /* as the twin: a code is an exact int */
    if (PyObject_GetBuffer(args[0], &view, PyBUF_SIMPLE) < 0) { PyErr_Clear(); Py_RETURN_NONE; }
    long code = PyLong_AsLong(args[1]);
    Py_ssize_t n = PyLong_AsSsize_t(args[2]);
    if ((code == -1 || n == -1) && PyErr_Occurred()) { PyBuffer_Release(&view); return NULL; }
    if (n < 0) { PyBuffer_Release(&view); Py_RETURN_NONE; }
    reader r = {(const unsigned char *)view.buf, (const unsigned char *)view.buf + view.len};
    PyObject *values = NULL, *kobj = NULL, *step = NULL;
    const unsigned char *b;
    uint64_t count, v;
    int neg;
    if (take(&r, 1, &b) < 0) goto decline;
    if ((b[0] & 0xf0) == 0x90) count = b[0] & 0x0f;
    else if (b[0] == 0xdc) { if (take(&r, 2, &b) < 0) goto decline; count = get_be(b, 2); }
    else if (b[0] == 0xdd) { if (take(&r, 4, &b) < 0) goto decline; count = get_be(b, 4); }
    else goto decline;
    if (count != (uint64_t)n + 2) goto decline;
    if (read_int(&r, &v, &neg) < 0 || neg || v != (uint64_t)code) goto decline;
    if (read_int(&r, &v, &neg) < 0 || neg) goto decline;
    values = PyList_New(n);
    if (values == NULL) goto fail;
    for (Py_ssize_t i = 0; i < n; i++) {
        double d;
        if (read_float(&r, &d) < 0 || !isfinite(d)) goto decline;
        PyObject *f = PyFloat_FromDouble(d);
        if (f == NULL) goto fail;
        PyList_SET_ITEM(values, i, f);
    }
    if (r.p != r.end) goto decline;  /* msgpack.unpackb refuses extra data */
    kobj = PyLong_FromUnsignedLongLong(v);
    if (kobj == NULL) goto fail;
    step = step_type->tp_alloc(step_type, 2);
    if (step == NULL) goto fail;
    PyTuple_SET_ITEM(step, 0, kobj);
    PyTuple_SET_ITEM(step, 1, values);
    PyBuffer_Release(&view);
    return step;
decline:
    Py_XDECREF(values);
    PyBuffer_Release(&view);
    Py_RETURN_NONE;
fail:
    Py_XDECREF(values);
    Py_XDECREF(kobj);
    PyBuffer_Release(&view);
    return NULL;
}

static PyObject *bind(PyObject *self, PyObject *cls) {
    if (!PyType_Check(cls) || !PyType_IsSubtype((PyTypeObject *)cls, &PyTuple_Type)) {
        PyErr_SetString(PyExc_TypeError, "bind(Step): a tuple subclass");
        return NULL;
    }
    Py_INCREF(cls);
    Py_XSETREF(step_type, (PyTypeObject *)cls);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"pack_step", (PyCFunction)(void (*)(void))pack_step, METH_FASTCALL,
     "pack_step(code, k, values, n) -> bytes | None"},
    {"unpack_step", (PyCFunction)(void (*)(void))unpack_step, METH_FASTCALL,
     "unpack_step(payload, code, n) -> Step | None"},
    {"bind", bind, METH_O, "bind(Step): the type unpack_step returns"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "protocol._stepcodec",
                                    "The per-step codec, compiled (see protocol/step_codec.py).", -1, methods};

PyMODINIT_FUNC PyInit__stepcodec(void) { return PyModule_Create(&module); }
