/*
 * drive.c - the inner loop of orchestrator/master.py in C (docs/native_wrapper.md, "the master's
 * loop"): for each communication point k in [k0, k1), exactly as Master._loop does it, read the
 * outputs of every instance (one fmi2GetReal per block), copy the connections, set the inputs
 * (one fmi2SetReal per block), read the recorded variables that are not outputs, gather the
 * row, then call fmi2DoStep(t_k, h) of every instance in order.  The FMI functions are the
 * ones FMPy loaded (their addresses); the buffers are the master's own ctypes buffers, so the
 * Python loop and this one share every value.  Only Real blocks of FMI 2.0 instances, without
 * test signals or mapped connections, are driven here; the master runs every other step (and
 * the steps with an event) in Python.
 *
 * The recorded rows go to rows[(k - k0) * n_cols ...] and their times to times[k - k0] (the
 * master hands them to its recorder).  Returns 0 when every step in [k0, k1) is done, else
 * 1 + the index of the failing call in the order reads, writes, posts, steps (*status its FMI
 * status, above fmi2Warning as FMPy raises it, *k_failed its step).
 * Optional timing: step_seconds[i] accumulates the wall time of instance i's fmi2DoStep and
 * samples[(k - k0) * n_steps + i] holds each one.
 *
 * Built by orchestrator/native_loop.py with the system C compiler into a private temporary
 * folder, once per process; without a compiler the master keeps its Python loop.
 */
#define _POSIX_C_SOURCE 200809L
#include <stddef.h>
#include <string.h>
#include <time.h>

typedef int (*AccessFn)(void *c, const unsigned int *vr, size_t n, double *values);
typedef int (*StepFn)(void *c, double t, double h, int noSetFMUStatePriorToCurrentPoint);

typedef struct {
    void *fn;                 /* fmi2GetReal or fmi2SetReal */
    void *c;                  /* the instance */
    const unsigned int *vr;
    size_t n;
    double *buf;
} Access;

typedef struct {
    double *dst;
    const double *src;
} Copy;

typedef struct {
    void *fn;                 /* fmi2DoStep */
    void *c;
} Step;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

__attribute__((visibility("default")))
int maglev_drive(long k0, long k1, double h, const Access *reads, int n_reads, const Copy *routes,
                 int n_routes, const Access *writes, int n_writes, const Access *posts, int n_posts,
                 const Copy *gathers, int n_gathers, double *row, long n_cols, double *rows,
                 double *times, const Step *steps, int n_steps, double *step_seconds, double *samples,
                 int *status, long *k_failed) {
    for (long k = k0; k < k1; k++) {
        const double t = (double)k * h;
        int st;
        *k_failed = k;
        for (int i = 0; i < n_reads; i++)
            if ((st = ((AccessFn)reads[i].fn)(reads[i].c, reads[i].vr, reads[i].n, reads[i].buf)) > 1) {
                *status = st;
                return 1 + i;
            }
        for (int i = 0; i < n_routes; i++) *routes[i].dst = *routes[i].src;
        for (int i = 0; i < n_writes; i++)
            if ((st = ((AccessFn)writes[i].fn)(writes[i].c, writes[i].vr, writes[i].n, writes[i].buf)) > 1) {
                *status = st;
                return 1 + n_reads + i;
            }
        for (int i = 0; i < n_posts; i++)
            if ((st = ((AccessFn)posts[i].fn)(posts[i].c, posts[i].vr, posts[i].n, posts[i].buf)) > 1) {
                *status = st;
                return 1 + n_reads + n_writes + i;
            }
        for (int g = 0; g < n_gathers; g++) *gathers[g].dst = *gathers[g].src;
        times[k - k0] = t;                              /* the recorded row of t_k */
        memcpy(rows + (k - k0) * n_cols, row, (size_t)n_cols * sizeof *row);
        for (int i = 0; i < n_steps; i++) {
            double t0 = step_seconds ? now() : 0.0;
            st = ((StepFn)steps[i].fn)(steps[i].c, t, h, 1);
            if (step_seconds) {
                double dt = now() - t0;
                step_seconds[i] += dt;
                if (samples) samples[(k - k0) * n_steps + i] = dt;
            }
            if (st > 1) {
                *status = st;
                return 1 + n_reads + n_writes + n_posts + i;
            }
        }
    }
    return 0;
}
