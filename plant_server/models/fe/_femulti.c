/* The small system of several pantographs on one FE catenary, compiled: models/fe/multi_step.py's
 * solve_small, the same equations (its Python twin is the reference).
 *
 * After the catenary's predict (u0 = S^-1 b) and one response per contact point (G_j = S^-1 g_j),
 * every pantograph's q_i, every contact force F_i and the slack droppers' corrections c solve one
 * dense system whose active sets (each contact closed?, which droppers slack, each pantograph's
 * stops) are iterated to a fixed point, warm-started from the last step's. The catenary enters
 * only through its projections, computed by the caller: gG[i][j] = g_i . G_j, gap_i = pen0_i - h0_i
 * - g_i . u0, gZ[i] = g_i . Z (Z = S^-1 B), BTu0 = B^T u0, BZ = B^T S^-1 B. No allocation.
 */
#include "_febuf.h"

#define MAX_PANTOGRAPHS 16
#define MAX_UNITS 4 /* stop units of one pantograph: 1 (head) or 2 (a rolling head's units) */

/* multi(ms, mats, r, f, q, qd, qdd, nus, stop_dv, stop_k, ds, kc, gap, consts, gG, gZ, BTu0, BZ, N0,
 *       slack_on, max_passes, on, slack, sigma, pq, s, c, F, f_stop, info, work)
 * ms (int64, P): each pantograph's coordinates; mats: per pantograph its Sp, Mp, Cp (3 m_i^2 each,
 * in order); r, f, q, qd, qdd: per pantograph its contact row, forces at the step's end and state
 * (m_i each, in order); nus (int64, P): its stop units (0 without a stop stiffness); stop_dv
 * (nu_i m_i each), stop_k (nu_i each); ds, kc, gap (P): free stroke, contact stiffness, the gap
 * above. consts: a0..a5, w0, w1, kd. gG (P*P), gZ (P*nd), BTu0 (nd), BZ (nd*nd), N0 (nd).
 * State in and out: on (int64, P), slack (bool, nd), sigma (int64, sum nu_i). Out: pq (3 sum m_i:
 * every q, then every qd, then every qdd), s (int64, nd) and c (nd): the slack droppers and their
 * corrections first; F, f_stop (P); info (3: passes, converged 1/0, number of slack droppers).
 * work: N (N + 1) + nd + sum m_i doubles, N = sum m_i + P + nd. */
PyObject *fe_multi(PyObject *self, PyObject *args) {
    enum { E_MS, E_MATS, E_R, E_F, E_Q, E_QD, E_QDD, E_NU, E_SDV, E_SK, E_DS, E_KC, E_GAP, E_K, E_GG, E_GZ, E_BTU,
           E_BZ, E_N0, E_ON, E_SL, E_SG, E_PQ, E_S, E_C, E_FO, E_FS, E_INFO, E_WORK, E_NB };
    static const char *names[E_NB] = {"ms", "mats", "r", "f", "q", "qd", "qdd", "nus", "stop_dv", "stop_k", "ds",
                                      "kc", "gap", "consts", "gG", "gZ", "BTu0", "BZ", "N0", "on", "slack", "sigma",
                                      "pq", "s", "c", "F", "f_stop", "info", "work"};
    static const char fmts[E_NB] = {'q', 'd', 'd', 'd', 'd', 'd', 'd', 'q', 'd', 'd', 'd', 'd', 'd', 'd', 'd',
                                    'd', 'd', 'd', 'd', 'q', '?', 'q', 'd', 'q', 'd', 'd', 'd', 'd', 'd'};
    if (PyTuple_GET_SIZE(args) != E_NB + 2) {
        PyErr_SetString(PyExc_TypeError, "multi: 31 arguments are needed (models/fe/_femulti.c)");
        return NULL;
    }
    PyObject *o[E_NB];
    for (int i = 0; i < E_NB; i++) o[i] = PyTuple_GET_ITEM(args, i < E_ON ? i : i + 2);
    int slack_on = PyObject_IsTrue(PyTuple_GET_ITEM(args, E_ON));
    int max_passes = (int)PyLong_AsLong(PyTuple_GET_ITEM(args, E_ON + 1));
    if (slack_on < 0 || PyErr_Occurred()) return NULL;
    Buf b[E_NB];
    if (get_bufs(o, b, E_NB, fmts, names, WRITABLE_FROM(E_ON)) != 0) return NULL;
    const Py_ssize_t P = LEN(b[E_MS]), nd = LEN(b[E_N0]);
    const long long *ms = I(b[E_MS]), *nus = I(b[E_NU]);
    Py_ssize_t mq = 0, mm = 0, nu_all = 0, dv_all = 0;
    int ok = P >= 1 && P <= MAX_PANTOGRAPHS && LEN(b[E_NU]) == P;
    for (Py_ssize_t i = 0; ok && i < P; i++) {
        ok = ms[i] >= 1 && nus[i] >= 0 && nus[i] <= MAX_UNITS;
        mq += ms[i];
        mm += 3 * ms[i] * ms[i];
        nu_all += nus[i];
        dv_all += nus[i] * ms[i];
    }
    const Py_ssize_t Nmax = mq + P + nd;
    ok = ok && LEN(b[E_MATS]) == mm && LEN(b[E_R]) == mq && LEN(b[E_F]) == mq && LEN(b[E_Q]) == mq &&
         LEN(b[E_QD]) == mq && LEN(b[E_QDD]) == mq && LEN(b[E_SDV]) == dv_all && LEN(b[E_SK]) == nu_all &&
         LEN(b[E_DS]) == P && LEN(b[E_KC]) == P && LEN(b[E_GAP]) == P && LEN(b[E_K]) == 9 &&
         LEN(b[E_GG]) == P * P && LEN(b[E_GZ]) == P * nd && LEN(b[E_BTU]) == nd && LEN(b[E_BZ]) == nd * nd &&
         LEN(b[E_ON]) == P && LEN(b[E_SL]) == nd && LEN(b[E_SG]) == nu_all && LEN(b[E_PQ]) == 3 * mq &&
         LEN(b[E_S]) == nd && LEN(b[E_C]) == nd && LEN(b[E_FO]) == P && LEN(b[E_FS]) == P && LEN(b[E_INFO]) == 3 &&
         LEN(b[E_WORK]) >= Nmax * (Nmax + 1) + nd + mq && max_passes >= 1;
    if (!ok) {
        release(b, E_NB);
        PyErr_SetString(PyExc_ValueError, "multi: array sizes do not agree");
        return NULL;
    }
    const double *mats = D(b[E_MATS]), *r = D(b[E_R]), *fx = D(b[E_F]), *q0 = D(b[E_Q]), *qd0 = D(b[E_QD]);
    const double *qdd0 = D(b[E_QDD]), *sdv = D(b[E_SDV]), *sk = D(b[E_SK]), *ds = D(b[E_DS]), *kc = D(b[E_KC]);
    const double *gap = D(b[E_GAP]), *K = D(b[E_K]), *gG = D(b[E_GG]), *gZ = D(b[E_GZ]), *BTu0 = D(b[E_BTU]);
    const double *bz = D(b[E_BZ]), *N0 = D(b[E_N0]);
    const double a0 = K[0], a1 = K[1], a2 = K[2], a3 = K[3], a4 = K[4], a5 = K[5], w0 = K[6], w1 = K[7], kd = K[8];
    long long *on_io = I(b[E_ON]), *sig_io = I(b[E_SG]), *s = I(b[E_S]);
    char *sl_io = (char *)b[E_SL].view.buf;
    double *pq = D(b[E_PQ]), *c = D(b[E_C]), *Fo = D(b[E_FO]), *fs = D(b[E_FS]), *info = D(b[E_INFO]);
    double *A = D(b[E_WORK]), *nsl = A + Nmax * (Nmax + 1), *bq = nsl + nd;
    double *q = pq, *qd = pq + mq, *qdd = pq + 2 * mq;
    Py_ssize_t qo[MAX_PANTOGRAPHS], mo[MAX_PANTOGRAPHS], uo[MAX_PANTOGRAPHS], vo[MAX_PANTOGRAPHS];
    int on[MAX_PANTOGRAPHS], sg[MAX_PANTOGRAPHS * MAX_UNITS], nsg[MAX_PANTOGRAPHS * MAX_UNITS];
    int failed = 0, converged = 0, passes = 0;
    Py_ssize_t ns = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0, oq = 0, om = 0, ou = 0, ov = 0; i < P; i++) { /* each pantograph's offsets */
        qo[i] = oq; mo[i] = om; uo[i] = ou; vo[i] = ov;
        oq += ms[i]; om += 3 * ms[i] * ms[i]; ou += nus[i]; ov += nus[i] * ms[i];
        on[i] = on_io[i] != 0;
    }
    for (Py_ssize_t u = 0; u < nu_all; u++) sg[u] = (int)sig_io[u];
    for (Py_ssize_t i = 0; i < P; i++) { /* each pantograph's Newmark load */
        const Py_ssize_t m = ms[i];
        const double *Mp = mats + mo[i] + m * m, *Cp = Mp + m * m;
        const double *qi = q0 + qo[i], *qdi = qd0 + qo[i], *qddi = qdd0 + qo[i];
        for (Py_ssize_t a = 0; a < m; a++) {
            double sm = 0.0, sc = 0.0;
            for (Py_ssize_t k = 0; k < m; k++) {
                sm += Mp[a * m + k] * (a0 * qi[k] + a2 * qdi[k] + a3 * qddi[k]);
                sc += Cp[a * m + k] * (a1 * qi[k] + a4 * qdi[k] + a5 * qddi[k]);
            }
            bq[qo[i] + a] = fx[qo[i] + a] + sm + sc;
        }
    }
    double *F = Fo; /* the contact forces, once the system is solved */
    for (passes = 1; passes <= max_passes; passes++) {
        ns = 0;
        for (Py_ssize_t j = 0; j < nd; j++)
            if (sl_io[j]) s[ns++] = j;
        const Py_ssize_t N = mq + P + ns, w = N + 1;
        for (Py_ssize_t i = 0; i < N * w; i++) A[i] = 0.0;
        for (Py_ssize_t i = 0; i < P; i++) {
            const Py_ssize_t m = ms[i], o0 = qo[i], row = mq + i;
            const double *Sp = mats + mo[i], *dv = sdv + vo[i], *ri = r + o0;
            const int *sgi = sg + uo[i];
            for (Py_ssize_t a = 0; a < m; a++) {
                double load = bq[o0 + a];
                for (Py_ssize_t k = 0; k < m; k++) {
                    double v = Sp[a * m + k];
                    for (Py_ssize_t u = 0; u < nus[i]; u++)
                        if (sgi[u]) v += sk[uo[i] + u] * dv[u * m + a] * dv[u * m + k];
                    A[(o0 + a) * w + o0 + k] = v;
                }
                for (Py_ssize_t u = 0; u < nus[i]; u++) load += sgi[u] * sk[uo[i] + u] * ds[i] * dv[u * m + a];
                A[(o0 + a) * w + row] = ri[a];
                A[(o0 + a) * w + N] = load;
            }
            if (on[i]) {
                for (Py_ssize_t k = 0; k < m; k++) A[row * w + o0 + k] = -kc[i] * ri[k];
                for (Py_ssize_t j = 0; j < P; j++) A[row * w + mq + j] = kc[i] * gG[i * P + j];
                A[row * w + row] += 1.0;
                for (Py_ssize_t l = 0; l < ns; l++) A[row * w + mq + P + l] = kc[i] * gZ[i * nd + s[l]];
                A[row * w + N] = kc[i] * gap[i];
            } else {
                A[row * w + row] = 1.0;
            }
        }
        for (Py_ssize_t l = 0; l < ns; l++) {
            double *rw = A + (mq + P + l) * w;
            for (Py_ssize_t j = 0; j < P; j++) rw[mq + j] = -kd * gZ[j * nd + s[l]];
            for (Py_ssize_t l2 = 0; l2 < ns; l2++) rw[mq + P + l2] = (l == l2 ? 1.0 : 0.0) - kd * bz[s[l] * nd + s[l2]];
            rw[N] = N0[s[l]] + kd * BTu0[s[l]];
        }
        if (gauss(A, N) != 0) { failed = 1; break; }
        for (Py_ssize_t i = 0; i < mq; i++) q[i] = A[i * w + N];
        for (Py_ssize_t i = 0; i < P; i++) Fo[i] = A[(mq + i) * w + N];
        for (Py_ssize_t l = 0; l < ns; l++) c[l] = A[(mq + P + l) * w + N];
        int same = 1, new_on[MAX_PANTOGRAPHS];
        for (Py_ssize_t i = 0; i < P; i++) {
            double pen = gap[i];
            for (Py_ssize_t k = 0; k < ms[i]; k++) pen += r[qo[i] + k] * q[qo[i] + k];
            for (Py_ssize_t j = 0; j < P; j++) pen -= gG[i * P + j] * F[j];
            for (Py_ssize_t l = 0; l < ns; l++) pen -= gZ[i * nd + s[l]] * c[l];
            new_on[i] = pen > 0.0;
            same = same && new_on[i] == on[i];
        }
        if (slack_on) {
            for (Py_ssize_t d = 0; d < nd; d++) {
                double t = BTu0[d];
                for (Py_ssize_t j = 0; j < P; j++) t += gZ[j * nd + d] * F[j];
                for (Py_ssize_t l = 0; l < ns; l++) t += bz[d * nd + s[l]] * c[l];
                nsl[d] = N0[d] + kd * t < 0.0 ? 1.0 : 0.0;
                same = same && (nsl[d] != 0.0) == (sl_io[d] != 0);
            }
        }
        for (Py_ssize_t i = 0; i < P; i++) {
            const double *dv = sdv + vo[i];
            for (Py_ssize_t u = 0; u < nus[i]; u++) {
                double rel = 0.0;
                for (Py_ssize_t k = 0; k < ms[i]; k++) rel += dv[u * ms[i] + k] * q[qo[i] + k];
                int v = rel > ds[i] ? 1 : (rel < -ds[i] ? -1 : 0);
                nsg[uo[i] + u] = v;
                same = same && v == sg[uo[i] + u];
            }
        }
        if (same) { converged = 1; break; }
        for (Py_ssize_t i = 0; i < P; i++) on[i] = new_on[i];
        if (slack_on)
            for (Py_ssize_t d = 0; d < nd; d++) sl_io[d] = nsl[d] != 0.0;
        for (Py_ssize_t u = 0; u < nu_all; u++) sg[u] = nsg[u];
    }
    if (!failed) {
        if (passes > max_passes) passes = max_passes;
        for (Py_ssize_t i = 0; i < mq; i++) { /* every pantograph's Newmark update */
            qdd[i] = a0 * (q[i] - q0[i]) - a2 * qd0[i] - a3 * qdd0[i];
            qd[i] = qd0[i] + w0 * qdd0[i] + w1 * qdd[i];
        }
        for (Py_ssize_t i = 0; i < P; i++) {
            const double *dv = sdv + vo[i];
            double f_stop = 0.0;
            for (Py_ssize_t u = 0; u < nus[i]; u++) {
                if (!sg[uo[i] + u]) continue;
                double rel = 0.0;
                for (Py_ssize_t k = 0; k < ms[i]; k++) rel += dv[u * ms[i] + k] * q[qo[i] + k];
                f_stop += -sk[uo[i] + u] * (rel - sg[uo[i] + u] * ds[i]);
            }
            fs[i] = f_stop;
            if (!on[i]) Fo[i] = 0.0;
            on_io[i] = on[i];
        }
        for (Py_ssize_t u = 0; u < nu_all; u++) sig_io[u] = sg[u];
    }
    Py_END_ALLOW_THREADS
    if (failed) {
        release(b, E_NB);
        PyErr_SetString(PyExc_ArithmeticError, "multi: the contacts/droppers system is singular");
        return NULL;
    }
    info[0] = passes;
    info[1] = converged;
    info[2] = (double)ns;
    release(b, E_NB);
    Py_RETURN_NONE;
}
