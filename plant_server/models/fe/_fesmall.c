/* The FE step's small system, compiled: models/fe/step.py's _solve_small, the same equations.
 *
 * After the catenary's predict (u0 = S^-1 b, G = S^-1 g), the contact force F, the slack
 * droppers' corrections c and the pantograph's coordinates q solve one small dense system whose
 * active sets (contact closed?, which droppers slack, each stop's side) are iterated to a fixed
 * point, warm-started from the last step's. In Python each pass is some twenty numpy calls on
 * arrays of 2..100 numbers, which cost more than the catenary's 9602-dof solve; here a pass is
 * a few hundred flops. Partial-pivoting Gaussian elimination, as LAPACK's gesv (numpy's
 * solve) does it: the two paths agree to rounding (tests/plant_server/models/fe/test_fe_kernel.py).
 * No allocation: the caller's work array holds the system.
 */
#include "_febuf.h"

#define MAX_UNITS 4 /* stop units: 1 (head) or 2 (a rolling head's suspension units) */

/* small(mats, r, f, q, qd, qdd, stop_dv, stop_k, consts, u0, G, gi, gv, Z, BZ, d_up, d_cw, N0,
 *       slack_on, max_passes, on, slack, sigma, pq, s, c, info, work)
 * The pantograph: mats (3*m*m) = its Newmark matrix Sp, Mp and Cp; r (m) the contact row, f (m)
 * the forces at the step's end, q, qd, qdd (m) its state; stop_dv (nu*m), stop_k (nu): the stop
 * units (nu = 0 without stops). consts: a0..a5 (Newmark), w0, w1 (h (1 - gamma), h gamma), ds
 * (the stops' free stroke), kc, kd (contact and dropper stiffness), gap0 = pen0 - h0.
 * The catenary: u0, G (n), gi (int64), gv: the predict's outputs and the contact point's dofs and
 * weights; Z (n*nd) = S^-1 B (C order), BZ (nd*nd) = B^T S^-1 B, d_up, d_cw (int64, nd), N0 (nd).
 * State in and out: on (int64, 1), slack (bool, nd), sigma (int64, nu). Out: pq (3*m) the
 * pantograph's new q, qd, qdd; s (int64, nd: the slack droppers of the last solve first), c (nd:
 * their corrections first), info (5: F, stop force, passes, converged 1/0, number of slack
 * droppers). work: (m+1+nd)(m+2+nd) + 4 nd. */
PyObject *fe_small(PyObject *self, PyObject *args) {
    enum { E_MATS, E_R, E_F, E_Q, E_QD, E_QDD, E_SDV, E_SK, E_K, E_U0, E_G, E_GI, E_GV, E_ZT, E_BZ, E_DUP, E_DCW,
           E_N0, E_ON, E_SL, E_SG, E_PQ, E_S, E_C, E_INFO, E_WORK, E_NB };
    static const char *names[E_NB] = {"mats", "r", "f", "q", "qd", "qdd", "stop_dv", "stop_k", "consts", "u0",
                                      "G", "gi", "gv", "Z", "BZ", "d_up", "d_cw", "N0", "on", "slack", "sigma",
                                      "pq", "s", "c", "info", "work"};
    static const char fmts[E_NB] = {'d', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'q', 'd',
                                    'd', 'd', 'q', 'q', 'd', 'q', '?', 'q', 'd', 'q', 'd', 'd', 'd'};
    PyObject *o[E_NB];
    int slack_on, max_passes;
    if (PyTuple_GET_SIZE(args) != E_NB + 2) {
        PyErr_SetString(PyExc_TypeError, "small: 28 arguments are needed (models/fe/_fesmall.c)");
        return NULL;
    }
    for (int i = 0; i < E_NB; i++) o[i] = PyTuple_GET_ITEM(args, i < E_ON ? i : i + 2);
    slack_on = PyObject_IsTrue(PyTuple_GET_ITEM(args, E_ON));
    max_passes = (int)PyLong_AsLong(PyTuple_GET_ITEM(args, E_ON + 1));
    if (slack_on < 0 || PyErr_Occurred()) return NULL;
    Buf b[E_NB];
    if (get_bufs(o, b, E_NB, fmts, names, WRITABLE_FROM(E_ON)) != 0) return NULL;
    const Py_ssize_t m = LEN(b[E_R]), nu = LEN(b[E_SK]), n = LEN(b[E_U0]), ng = LEN(b[E_GI]), nd = LEN(b[E_N0]);
    const Py_ssize_t Nmax = m + 1 + nd;
    int ok = m >= 1 && LEN(b[E_MATS]) == 3 * m * m && LEN(b[E_F]) == m && LEN(b[E_Q]) == m && LEN(b[E_QD]) == m &&
             LEN(b[E_QDD]) == m && nu <= MAX_UNITS && LEN(b[E_SDV]) == nu * m && LEN(b[E_K]) == 12 &&
             LEN(b[E_G]) == n && LEN(b[E_GV]) == ng && ng >= 1 && LEN(b[E_ZT]) == nd * n &&
             LEN(b[E_BZ]) == nd * nd && LEN(b[E_DUP]) == nd && LEN(b[E_DCW]) == nd && LEN(b[E_ON]) == 1 &&
             LEN(b[E_SL]) == nd && LEN(b[E_SG]) == nu && LEN(b[E_PQ]) == 3 * m && LEN(b[E_S]) == nd &&
             LEN(b[E_C]) == nd && LEN(b[E_INFO]) == 5 && LEN(b[E_WORK]) >= Nmax * (Nmax + 1) + 4 * nd &&
             max_passes >= 1;
    const long long *gi = I(b[E_GI]), *dup = I(b[E_DUP]), *dcw = I(b[E_DCW]);
    for (Py_ssize_t i = 0; ok && i < ng; i++) ok = gi[i] >= 0 && gi[i] < n;
    for (Py_ssize_t i = 0; ok && i < nd; i++) ok = dup[i] >= 0 && dup[i] < n && dcw[i] >= 0 && dcw[i] < n;
    if (!ok) {
        release(b, E_NB);
        PyErr_SetString(PyExc_ValueError, "small: array sizes or dof indices do not agree");
        return NULL;
    }
    const double *Sp = D(b[E_MATS]), *Mp = Sp + m * m, *Cp = Mp + m * m, *r = D(b[E_R]), *fx = D(b[E_F]);
    const double *q0 = D(b[E_Q]), *qd0 = D(b[E_QD]), *qdd0 = D(b[E_QDD]), *sdv = D(b[E_SDV]), *sk = D(b[E_SK]);
    const double *K = D(b[E_K]), *u0 = D(b[E_U0]), *Gv = D(b[E_G]), *gv = D(b[E_GV]), *zt = D(b[E_ZT]);
    const double *bz = D(b[E_BZ]), *N0 = D(b[E_N0]);
    const double a0 = K[0], a1 = K[1], a2 = K[2], a3 = K[3], a4 = K[4], a5 = K[5], w0 = K[6], w1 = K[7];
    const double ds = K[8], kc = K[9], kd = K[10], gap0 = K[11];
    long long *on_io = I(b[E_ON]), *sig_io = I(b[E_SG]), *s = I(b[E_S]);
    char *sl_io = (char *)b[E_SL].view.buf;
    double *pq = D(b[E_PQ]), *q = pq, *qd = pq + m, *qdd = pq + 2 * m;
    double *c = D(b[E_C]), *info = D(b[E_INFO]), *A = D(b[E_WORK]);
    double *gZ = A + Nmax * (Nmax + 1), *BTu0 = gZ + nd, *slk = BTu0 + nd, *nsl = slk + nd;
    int failed = 0, converged = 0, passes = 0;
    Py_ssize_t ns = 0;
    double F = 0.0;
    int on = on_io[0] != 0, sg[MAX_UNITS], nsg[MAX_UNITS];
    Py_BEGIN_ALLOW_THREADS
    double gG = 0.0, gu0 = 0.0;
    for (Py_ssize_t k = 0; k < ng; k++) {
        gG += gv[k] * Gv[gi[k]];
        gu0 += gv[k] * u0[gi[k]];
    }
    for (Py_ssize_t j = 0; j < nd; j++) gZ[j] = 0.0;
    for (Py_ssize_t k = 0; k < ng; k++) { /* gZ = B^T S^-1 g (S symmetric): rows gi of Z, each contiguous */
        const double *zr = zt + gi[k] * nd;
        for (Py_ssize_t j = 0; j < nd; j++) gZ[j] += gv[k] * zr[j];
    }
    for (Py_ssize_t j = 0; j < nd; j++) {
        BTu0[j] = u0[dup[j]] - u0[dcw[j]];
        slk[j] = sl_io[j] ? 1.0 : 0.0;
    }
    for (Py_ssize_t u = 0; u < nu; u++) sg[u] = (int)sig_io[u];
    const double gap = gap0 - gu0;
    double *bq = qd; /* the pantograph's Newmark load, kept in qd's slot until q is known */
    for (Py_ssize_t i = 0; i < m; i++) {
        double sm = 0.0, sc = 0.0;
        for (Py_ssize_t k = 0; k < m; k++) {
            sm += Mp[i * m + k] * (a0 * q0[k] + a2 * qd0[k] + a3 * qdd0[k]);
            sc += Cp[i * m + k] * (a1 * q0[k] + a4 * qd0[k] + a5 * qdd0[k]);
        }
        bq[i] = fx[i] + sm + sc;
    }
    for (passes = 1; passes <= max_passes; passes++) {
        ns = 0;
        for (Py_ssize_t j = 0; j < nd; j++)
            if (slk[j] != 0.0) s[ns++] = j;
        const Py_ssize_t N = m + 1 + ns, w = N + 1;
        for (Py_ssize_t i = 0; i < N * w; i++) A[i] = 0.0;
        for (Py_ssize_t i = 0; i < m; i++) {
            double load = bq[i];
            for (Py_ssize_t k = 0; k < m; k++) {
                double a = Sp[i * m + k];
                for (Py_ssize_t u = 0; u < nu; u++)
                    if (sg[u]) a += sk[u] * sdv[u * m + i] * sdv[u * m + k];
                A[i * w + k] = a;
            }
            for (Py_ssize_t u = 0; u < nu; u++) load += sg[u] * sk[u] * ds * sdv[u * m + i];
            A[i * w + m] = r[i];
            A[i * w + N] = load;
        }
        if (on) {
            for (Py_ssize_t k = 0; k < m; k++) A[m * w + k] = -kc * r[k];
            A[m * w + m] = 1.0 + kc * gG;
            for (Py_ssize_t j = 0; j < ns; j++) A[m * w + m + 1 + j] = kc * gZ[s[j]];
            A[m * w + N] = kc * gap;
        } else {
            A[m * w + m] = 1.0;
        }
        for (Py_ssize_t j = 0; j < ns; j++) {
            double *row = A + (m + 1 + j) * w;
            row[m] = -kd * gZ[s[j]];
            for (Py_ssize_t l = 0; l < ns; l++) row[m + 1 + l] = (j == l ? 1.0 : 0.0) - kd * bz[s[j] * nd + s[l]];
            row[N] = N0[s[j]] + kd * BTu0[s[j]];
        }
        if (gauss(A, N) != 0) { failed = 1; break; }
        for (Py_ssize_t i = 0; i < m; i++) q[i] = A[i * w + N];
        F = A[m * w + N];
        double rq = 0.0, zc = 0.0;
        for (Py_ssize_t i = 0; i < m; i++) rq += r[i] * q[i];
        for (Py_ssize_t j = 0; j < ns; j++) { c[j] = A[(m + 1 + j) * w + N]; zc += gZ[s[j]] * c[j]; }
        int new_on = rq + gap - gG * F - zc > 0.0, same = new_on == on;
        if (slack_on) {
            for (Py_ssize_t i = 0; i < nd; i++) {
                double t = BTu0[i] + gZ[i] * F;
                for (Py_ssize_t j = 0; j < ns; j++) t += bz[i * nd + s[j]] * c[j];
                nsl[i] = N0[i] + kd * t < 0.0 ? 1.0 : 0.0;
                same = same && nsl[i] == slk[i];
            }
        }
        for (Py_ssize_t u = 0; u < nu; u++) {
            double rel = 0.0;
            for (Py_ssize_t i = 0; i < m; i++) rel += sdv[u * m + i] * q[i];
            nsg[u] = rel > ds ? 1 : (rel < -ds ? -1 : 0);
            same = same && nsg[u] == sg[u];
        }
        if (same) { converged = 1; break; }
        on = new_on;
        if (slack_on)
            for (Py_ssize_t i = 0; i < nd; i++) slk[i] = nsl[i];
        for (Py_ssize_t u = 0; u < nu; u++) sg[u] = nsg[u];
    }
    Py_END_ALLOW_THREADS
    if (failed) {
        release(b, E_NB);
        PyErr_SetString(PyExc_ArithmeticError, "small: the contact/dropper system is singular");
        return NULL;
    }
    if (passes > max_passes) passes = max_passes;
    for (Py_ssize_t i = 0; i < m; i++) { /* the pantograph's Newmark update */
        qdd[i] = a0 * (q[i] - q0[i]) - a2 * qd0[i] - a3 * qdd0[i];
        qd[i] = qd0[i] + w0 * qdd0[i] + w1 * qdd[i];
    }
    double f_stop = 0.0;
    for (Py_ssize_t u = 0; u < nu; u++) {
        if (!sg[u]) continue;
        double rel = 0.0;
        for (Py_ssize_t i = 0; i < m; i++) rel += sdv[u * m + i] * q[i];
        f_stop += -sk[u] * (rel - sg[u] * ds);
    }
    on_io[0] = on;
    for (Py_ssize_t j = 0; j < nd; j++) sl_io[j] = slk[j] != 0.0;
    for (Py_ssize_t u = 0; u < nu; u++) sig_io[u] = sg[u];
    info[0] = on ? F : 0.0;
    info[1] = f_stop;
    info[2] = passes;
    info[3] = converged;
    info[4] = (double)ns;
    release(b, E_NB);
    Py_RETURN_NONE;
}
