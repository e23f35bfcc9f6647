/*
 * fmu_host: a minimal FMI 2.0 co-simulation host in C (no Python, no FMI library).
 *
 * It stands for the C hosts our FMUs must load in (fmusim, OMSimulator, Simulink, ...):
 * it dlopen()s each FMU binary with RTLD_NOW | RTLD_LOCAL, as those hosts do, and runs a
 * fixed-step Jacobi co-simulation exactly like the project's master (orchestrator/master.py):
 * at t_k = k h read the outputs, set the connected inputs, print a row, doStep(t_k, h).
 *
 * Build:  cc -std=c99 -O1 -o fmu_host fmu_host.c -ldl
 * Usage:  fmu_host PLAN_FILE         (rows "t,v1,v2,..." on stdout, log on stderr)
 *
 * PLAN_FILE is line based (fields separated by blanks; '#' starts a comment line):
 *   fmu NAME UNZIPDIR MODEL_IDENTIFIER GUID    load <UNZIPDIR>/binaries/linux64/<ID>.so
 *   real NAME VR VALUE                         start value (set in initialization mode)
 *   integer NAME VR VALUE
 *   string NAME VR TEXT...                     the rest of the line (one line of JSON)
 *   connect SRC VR DST VR                      Real output -> Real input, every step
 *   record NAME VR                             Real variable printed in every row
 *   initrecord NAME VR                         Real variable read in initialization mode (after
 *                                              the start values, before fmi2ExitInitializationMode)
 *                                              and printed as a line "#init,NAME,VR,VALUE"
 *   run N_STEPS STEP_SIZE                      last line: n steps of h seconds
 *
 * Lines starting with '#' on stdout are not rows ("#init,..." above; "#loop,N,SECONDS": the wall
 * time of the last N communication points, each from its fmi2GetReal to its last fmi2DoStep,
 * the first ten left out (they load compiled code); "#freed" once every instance is
 * terminated and freed, before the libraries are unloaded).
 *
 * Exit status: 0 on success, 2 for a bad plan, 3 if a library or symbol cannot be loaded,
 * 4 if an FMI call returns a status worse than fmi2Warning.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* ---- the FMI 2.0 types this host needs (FMI 2.0 standard, fmi2FunctionTypes.h) ---- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate_t)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment_t)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                        fmi2Boolean, fmi2Real);
typedef fmi2Status (*Component_t)(fmi2Component);
typedef fmi2Status (*GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                const fmi2Real *);
typedef fmi2Status (*SetInteger_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                   const fmi2Integer *);
typedef fmi2Status (*SetString_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                  const fmi2String *);
typedef fmi2Status (*DoStep_t)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*FreeInstance_t)(fmi2Component);

#define MAX_FMUS 8
#define MAX_ITEMS 256
#define MAX_LINE 65536

typedef struct {
    char name[64];
    void *lib;
    fmi2Component c;
    Instantiate_t instantiate;
    SetupExperiment_t setup;
    Component_t enter, exit_init, terminate;
    GetReal_t get_real;
    SetReal_t set_real;
    SetInteger_t set_integer;
    SetString_t set_string;
    DoStep_t do_step;
    FreeInstance_t free_instance;
} Fmu;

typedef struct { int fmu; fmi2ValueReference vr; char kind; double r; int i; char *s; } Start;
typedef struct { int src; fmi2ValueReference svr; int dst; fmi2ValueReference dvr; } Link;
typedef struct { int fmu; fmi2ValueReference vr; } Rec;

static Fmu fmus[MAX_FMUS];
static int n_fmus = 0;
static Start starts[MAX_ITEMS];
static int n_starts = 0;
static Link links[MAX_ITEMS];
static int n_links = 0;
static Rec recs[MAX_ITEMS];
static int n_recs = 0;
static Rec init_recs[MAX_ITEMS];
static int n_init_recs = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s|%d|%s] ", instance ? instance : "?", (int)status,
            category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message ? message : "", args);
    va_end(args);
    fputc('\n', stderr);
}

static void check(fmi2Status st, const char *what, const Fmu *f) {
    if (st > fmi2Warning) {
        fprintf(stderr, "fmu_host: %s of %s returned status %d\n", what, f->name, (int)st);
        exit(4);
    }
}

static int find_fmu(const char *name) {
    for (int i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0) return i;
    fprintf(stderr, "fmu_host: unknown FMU instance '%s' in plan\n", name);
    exit(2);
}

static void *sym(Fmu *f, const char *name) {
    void *p = dlsym(f->lib, name);
    if (p == NULL) {
        fprintf(stderr, "fmu_host: %s: symbol %s not found: %s\n", f->name, name, dlerror());
        exit(3);
    }
    return p;
}

static void load(Fmu *f, const char *unzipdir, const char *model_id) {
    char path[8192];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", unzipdir, model_id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", path, dlerror());
        exit(3);
    }
    f->instantiate = (Instantiate_t)sym(f, "fmi2Instantiate");
    f->setup = (SetupExperiment_t)sym(f, "fmi2SetupExperiment");
    f->enter = (Component_t)sym(f, "fmi2EnterInitializationMode");
    f->exit_init = (Component_t)sym(f, "fmi2ExitInitializationMode");
    f->terminate = (Component_t)sym(f, "fmi2Terminate");
    f->get_real = (GetReal_t)sym(f, "fmi2GetReal");
    f->set_real = (SetReal_t)sym(f, "fmi2SetReal");
    f->set_integer = (SetInteger_t)sym(f, "fmi2SetInteger");
    f->set_string = (SetString_t)sym(f, "fmi2SetString");
    f->do_step = (DoStep_t)sym(f, "fmi2DoStep");
    f->free_instance = (FreeInstance_t)sym(f, "fmi2FreeInstance");
}

int main(int argc, char **argv) {
    static char line[MAX_LINE];
    static char guids[MAX_FMUS][128];
    static char resources[MAX_FMUS][4200];
    long n_steps = -1;
    double h = 0.0;
    FILE *plan;
    if (argc != 2) {
        fprintf(stderr, "usage: %s PLAN_FILE\n", argv[0]);
        return 2;
    }
    plan = fopen(argv[1], "r");
    if (plan == NULL) {
        perror(argv[1]);
        return 2;
    }
    while (fgets(line, sizeof line, plan) != NULL) {
        char kw[16], a[64], b[4096], c[256], d[256];
        size_t len = strlen(line);
        while (len > 0 && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = '\0';
        if (len == 0 || line[0] == '#') continue;
        if (sscanf(line, "%15s", kw) != 1) continue;
        if (strcmp(kw, "fmu") == 0) {
            if (n_fmus == MAX_FMUS || sscanf(line, "%*s %63s %4095s %255s %127s", a, b, c, guids[n_fmus]) != 4) {
                fprintf(stderr, "fmu_host: bad line: %s\n", line);
                return 2;
            }
            Fmu *f = &fmus[n_fmus];
            snprintf(f->name, sizeof f->name, "%s", a);
            snprintf(resources[n_fmus], sizeof resources[n_fmus], "file://%s/resources", b);
            load(f, b, c);
            n_fmus++;
        } else if (strcmp(kw, "real") == 0 || strcmp(kw, "integer") == 0 || strcmp(kw, "string") == 0) {
            int off = 0;
            unsigned vr;
            Start *s = &starts[n_starts];
            if (n_starts == MAX_ITEMS || sscanf(line, "%*s %63s %u %n", a, &vr, &off) != 2 || off == 0) {
                fprintf(stderr, "fmu_host: bad line: %.200s\n", line);
                return 2;
            }
            s->fmu = find_fmu(a);
            s->vr = vr;
            s->kind = kw[0];
            if (kw[0] == 'r') s->r = strtod(line + off, NULL);
            else if (kw[0] == 'i') s->i = (int)strtol(line + off, NULL, 10);
            else s->s = strdup(line + off);
            n_starts++;
        } else if (strcmp(kw, "connect") == 0) {
            unsigned v1, v2;
            if (n_links == MAX_ITEMS || sscanf(line, "%*s %63s %u %255s %u", a, &v1, d, &v2) != 4) {
                fprintf(stderr, "fmu_host: bad line: %s\n", line);
                return 2;
            }
            links[n_links].src = find_fmu(a);
            links[n_links].svr = v1;
            links[n_links].dst = find_fmu(d);
            links[n_links].dvr = v2;
            n_links++;
        } else if (strcmp(kw, "record") == 0 || strcmp(kw, "initrecord") == 0) {
            unsigned vr;
            Rec *list = kw[0] == 'r' ? recs : init_recs;
            int *count = kw[0] == 'r' ? &n_recs : &n_init_recs;
            if (*count == MAX_ITEMS || sscanf(line, "%*s %63s %u", a, &vr) != 2) {
                fprintf(stderr, "fmu_host: bad line: %s\n", line);
                return 2;
            }
            list[*count].fmu = find_fmu(a);
            list[*count].vr = vr;
            (*count)++;
        } else if (strcmp(kw, "run") == 0) {
            if (sscanf(line, "%*s %ld %lf", &n_steps, &h) != 2 || n_steps < 0 || !(h > 0.0)) {
                fprintf(stderr, "fmu_host: bad line: %s\n", line);
                return 2;
            }
        } else {
            fprintf(stderr, "fmu_host: unknown keyword '%s'\n", kw);
            return 2;
        }
    }
    fclose(plan);
    if (n_fmus == 0 || n_steps < 0) {
        fprintf(stderr, "fmu_host: the plan needs at least one 'fmu' line and a 'run' line\n");
        return 2;
    }

    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    const double stop = (double)n_steps * h;
    for (int i = 0; i < n_fmus; i++) {
        Fmu *f = &fmus[i];
        f->c = f->instantiate(f->name, fmi2CoSimulation, guids[i], resources[i], &callbacks, 0, 1);
        if (f->c == NULL) {
            fprintf(stderr, "fmu_host: fmi2Instantiate of %s failed\n", f->name);
            return 4;
        }
        check(f->setup(f->c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment", f);
        check(f->enter(f->c), "fmi2EnterInitializationMode", f);
        for (int j = 0; j < n_starts; j++) {
            const Start *s = &starts[j];
            if (s->fmu != i) continue;
            if (s->kind == 'r') check(f->set_real(f->c, &s->vr, 1, &s->r), "fmi2SetReal", f);
            else if (s->kind == 'i') check(f->set_integer(f->c, &s->vr, 1, &s->i), "fmi2SetInteger", f);
            else {
                fmi2String text = s->s;
                check(f->set_string(f->c, &s->vr, 1, &text), "fmi2SetString", f);
            }
        }
        for (int j = 0; j < n_init_recs; j++) {
            double value;
            if (init_recs[j].fmu != i) continue;
            check(f->get_real(f->c, &init_recs[j].vr, 1, &value), "fmi2GetReal in initialization mode", f);
            printf("#init,%s,%u,%.17g\n", f->name, init_recs[j].vr, value);
        }
        check(f->exit_init(f->c), "fmi2ExitInitializationMode", f);
    }

    static double link_values[MAX_ITEMS];
    static double row[MAX_ITEMS];
    const long timed_from = n_steps > 20 ? 10 : 0;
    struct timespec t_start = {0, 0}, t_end = {0, 0};
    for (long k = 0; k <= n_steps; k++) {
        const double t = (double)k * h;
        if (k == timed_from) clock_gettime(CLOCK_MONOTONIC, &t_start);
        for (int j = 0; j < n_links; j++) {
            Fmu *f = &fmus[links[j].src];
            check(f->get_real(f->c, &links[j].svr, 1, &link_values[j]), "fmi2GetReal", f);
        }
        for (int j = 0; j < n_recs; j++) {
            Fmu *f = &fmus[recs[j].fmu];
            check(f->get_real(f->c, &recs[j].vr, 1, &row[j]), "fmi2GetReal", f);
        }
        for (int j = 0; j < n_links; j++) {
            Fmu *f = &fmus[links[j].dst];
            check(f->set_real(f->c, &links[j].dvr, 1, &link_values[j]), "fmi2SetReal", f);
        }
        printf("%.17g", t);
        for (int j = 0; j < n_recs; j++) printf(",%.17g", row[j]);
        putchar('\n');
        if (k == n_steps) break;
        for (int i = 0; i < n_fmus; i++)
            check(fmus[i].do_step(fmus[i].c, t, h, 1), "fmi2DoStep", &fmus[i]);
    }
    clock_gettime(CLOCK_MONOTONIC, &t_end);
    printf("#loop,%ld,%.9f\n", n_steps - timed_from, (double)(t_end.tv_sec - t_start.tv_sec) +
           1e-9 * (double)(t_end.tv_nsec - t_start.tv_nsec));
    for (int i = n_fmus - 1; i >= 0; i--) {
        check(fmus[i].terminate(fmus[i].c), "fmi2Terminate", &fmus[i]);
        fmus[i].free_instance(fmus[i].c);
    }
    printf("#freed\n");
    fflush(stdout);
    for (int i = n_fmus - 1; i >= 0; i--)   /* unload, as FMI hosts do */
        if (dlclose(fmus[i].lib) != 0) {
            fprintf(stderr, "fmu_host: dlclose of %s failed: %s\n", fmus[i].name, dlerror());
            return 3;
        }
    fflush(stdout);
    return 0;
}
