/* Test FMU: the PD of controller_client/controllers/pd.py as an FMI 3.0 co-simulation FMU in C,
 * operation for operation (compiled with -ffp-contract=off: no fused multiply-add).
 * Value references: 0 kp, 1 kd, 2 lo, 3 hi (parameters), 4 z_head, 5 vz_frame (inputs),
 * 6 force (output). The functions FMPy binds but a co-simulation run never calls are stubs
 * that fmu_kit.build_fmi3 appends. Built with -DFIXED_STEP=h (the fixedInternalStepSize its
 * model description declares), it computes as an FMU with a fixed internal step does: once per
 * internal step that ends inside the communication step, from the inputs it holds then; with
 * h coarser than the communication step its output is a staircase. */
#include <stdbool.h>
#include <stddef.h>
#include <stdlib.h>
#include <stdint.h>

#ifndef FIXED_STEP
#define FIXED_STEP 0.0
#endif

typedef struct { double v[7]; int have_ref; double ref; double start; long n; } PD;

static void compute(PD *pd) {
    double z = pd->v[4];
    if (!pd->have_ref) { pd->ref = z; pd->have_ref = 1; }
    double u = -(pd->v[0] * (z - pd->ref) + pd->v[1] * pd->v[5]);
    double lo = pd->v[2], hi = pd->v[3];
    double clipped = u > lo ? u : lo;         /* Python's max(lo, u) */
    pd->v[6] = hi < clipped ? hi : clipped;   /* Python's min(hi, ...) */
}

const char *fmi3GetVersion(void) { return "3.0"; }

void *fmi3InstantiateCoSimulation(const char *name, const char *token, const char *resources, bool visible,
                                  bool loggingOn, bool eventModeUsed, bool earlyReturnAllowed,
                                  const uint32_t required[], size_t nRequired, void *env, void *log,
                                  void *intermediateUpdate) {
    PD *pd = calloc(1, sizeof(PD));
    if (!pd) return NULL;
    pd->v[0] = 2000.0; pd->v[1] = 100.0; pd->v[2] = -2000.0; pd->v[3] = 2000.0;
    return pd;
}

void fmi3FreeInstance(void *inst) { free(inst); }

int fmi3EnterInitializationMode(void *inst, bool tolDef, double tol, double start, bool stopDef, double stop) {
    PD *pd = inst;
    pd->start = start; pd->n = 0;
    return 0;
}
int fmi3ExitInitializationMode(void *inst) { return 0; }
int fmi3Terminate(void *inst) { return 0; }
int fmi3Reset(void *inst) { ((PD *)inst)->have_ref = 0; ((PD *)inst)->n = 0; ((PD *)inst)->v[6] = 0.0; return 0; }

int fmi3SetFloat64(void *inst, const uint32_t vr[], size_t nvr, const double values[], size_t nValues) {
    PD *pd = inst;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] > 6) return 3;
        pd->v[vr[i]] = values[i];
    }
    return 0;
}

int fmi3GetFloat64(void *inst, const uint32_t vr[], size_t nvr, double values[], size_t nValues) {
    PD *pd = inst;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] > 6) return 3;
        values[i] = pd->v[vr[i]];
    }
    return 0;
}

int fmi3DoStep(void *inst, double t, double h, bool noSetPrior, bool *eventNeeded, bool *terminate,
               bool *earlyReturn, double *lastTime) {
    PD *pd = inst;
    if (FIXED_STEP <= 0.0) {
        compute(pd);
    } else {  /* the internal steps that end by t + h (times counted from the start: no drift) */
        while (pd->start + (pd->n + 1) * FIXED_STEP <= t + h + 1e-9 * FIXED_STEP) {
            compute(pd);
            pd->n++;
        }
    }
    *eventNeeded = false; *terminate = false; *earlyReturn = false; *lastTime = t + h;
    return 0;
}
