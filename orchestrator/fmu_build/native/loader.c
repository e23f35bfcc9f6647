/*
 * loader.c - binaries/linux64/<modelIdentifier>.so of our FMUs: the library the FMI host
 * dlopen()s.  It exports every function of the FMI 2.0 co-simulation interface and references
 * no Python symbol, so that any host can load it with RTLD_NOW | RTLD_LOCAL.
 *
 * At the first fmi2Instantiate it
 *   1. makes a Python runtime's symbols global (find_python below): the interpreter already in
 *      the process if its symbols are visible (FMPy, libcosimpy, Debian's static python3);
 *      otherwise a libpython3.X, dlopen()ed with RTLD_NOW | RTLD_GLOBAL from, in this order,
 *      the path in MAGLEV_LIBPYTHON, the soname through the normal search (ld.so.cache,
 *      LD_LIBRARY_PATH), and the absolute path recorded at build time, the last only if it
 *      passes a sudo-style safe-path check (owned by root or by us, no group/other write on
 *      the file and on every parent folder);
 *   2. dlopen()s the bridge <modelIdentifier>.python.so from its own folder (found with
 *      dladdr) with RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE; the bridge runs the Python slave.
 *      RTLD_GLOBAL puts the bridge's one exported lock (bridge.c, maglev_python_init_lock_v1)
 *      into the global scope, where every bridge of every FMU in the process finds the first
 *      one: the process-wide lock around the interpreter's initialization.  The bridge
 *      exports nothing else but its function table (-fvisibility=hidden), which each loader
 *      looks up through its own handle, so no other symbol of ours becomes global.
 * Every fmi2 call is then forwarded through the bridge's function table (maglev_fmi2.h).
 * Compiled with MAGLEV_FMI3, the loader exports the FMI 3.0 co-simulation interface instead
 * (loader_fmi3.c, included below; binaries/x86_64-linux/ of an FMI 3.0 FMU) and forwards to
 * the same bridge, whose one state machine serves both.
 * Failures are logged through the host's logger with status fmi2Error, whatever loggingOn.
 *
 * No RUNPATH, no NEEDED libpython: the search above is the whole policy.
 *
 * Compile-time definitions (orchestrator/fmu_build/native_build.py):
 *   MAGLEV_MODEL_IDENTIFIER  e.g. "ShaftPlantCurrent"
 *   MAGLEV_BRIDGE_FILE       file name of the bridge, e.g. "ShaftPlantCurrent.python.so"
 *   MAGLEV_PY_VERSION        "3.11": the runtime's major.minor must match the bridge's
 *   MAGLEV_LIBPYTHON_SONAME  e.g. "libpython3.11.so.1.0"
 *   MAGLEV_LIBPYTHON_BUILD   absolute path of the building interpreter's libpython, or ""
 *   MAGLEV_FMI3              (optional) export FMI 3.0 instead of FMI 2.0
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <link.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "maglev_fmi2.h"
#include "fmi_log_escape.h"

#ifndef MAGLEV_MODEL_IDENTIFIER
#error "MAGLEV_MODEL_IDENTIFIER must be defined"
#endif
#ifndef MAGLEV_BRIDGE_FILE
#error "MAGLEV_BRIDGE_FILE must be defined"
#endif
#ifndef MAGLEV_PY_VERSION
#error "MAGLEV_PY_VERSION must be defined"
#endif
#ifndef MAGLEV_LIBPYTHON_SONAME
#error "MAGLEV_LIBPYTHON_SONAME must be defined"
#endif
#ifndef MAGLEV_LIBPYTHON_BUILD
#define MAGLEV_LIBPYTHON_BUILD ""
#endif

#define EXPORT __attribute__((visibility("default")))

/* The bridge, once loaded (never unloaded: RTLD_NODELETE), shared by all instances of this
 * loader.  Guarded by g_lock while it is being loaded. */
static pthread_mutex_t g_lock = PTHREAD_MUTEX_INITIALIZER;
static const MaglevBridge *g_bridge = NULL;

/* ------------------------------------------------------------------ logging before the bridge */
/* The host's logger: FMI 2.0's callbacks, or FMI 3.0's logMessage (compiled with MAGLEV_FMI3). */
typedef struct {
    const fmi2CallbackFunctions *cb;
    fmi3LogMessageCallback log3;
    fmi3InstanceEnvironment env3;
    const char *instance;
} HostLogger;

/* FMI 2.0 messages are escaped for the host's logger by fmi_log_escape ('#' and '%' doubled);
 * FMI 3.0's logMessage takes plain text. */
static void host_log(const HostLogger *h, fmi2Status status, const char *fmt, ...) {
    char text[4096], escaped[8192];
    va_list args;
    const char *category = status >= fmi2Error ? "logStatusError" : "logStatusWarning";
    if (h->log3 == NULL && (h->cb == NULL || h->cb->logger == NULL)) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    if (h->log3 != NULL) {
        h->log3(h->env3, (fmi3Status)status, category, text);
        return;
    }
    fmi_log_escape(text, escaped, sizeof escaped);
    h->cb->logger(h->cb->componentEnvironment, h->instance ? h->instance : "", status, category,
                  escaped);
}

/* ------------------------------------------------------------------ finding a Python runtime */
/* A reason buffer collects why each candidate was not used, for the final error message. */
typedef struct { char text[3072]; size_t len; } Reasons;

static void add_reason(Reasons *r, const char *fmt, ...) {
    va_list args;
    if (r->len + 4 >= sizeof r->text) return;
    if (r->len) r->text[r->len++] = ';', r->text[r->len++] = ' ';
    va_start(args, fmt);
    int n = vsnprintf(r->text + r->len, sizeof r->text - r->len, fmt, args);
    va_end(args);
    if (n > 0) r->len = r->len + (size_t)n < sizeof r->text ? r->len + (size_t)n : sizeof r->text - 1;
}

/* "3.11" must be followed by a non-digit in Py_GetVersion() (so that 3.1 != 3.11). */
static int version_matches(const char *version) {
    size_t n = strlen(MAGLEV_PY_VERSION);
    return version != NULL && strncmp(version, MAGLEV_PY_VERSION, n) == 0 &&
           !(version[n] >= '0' && version[n] <= '9');
}

/* 1 if the process's Python runtime is the version this FMU was built for; its version goes
 * to `shown` for the message.  Py_Version (Python 3.11 on, a constant) is read where it
 * exists: Py_GetVersion() formats its answer into one static buffer at every call, so with two
 * FMUs (two loaders, two locks) instantiated at once by two threads, one could read the buffer
 * half rewritten by the other ("3.11.7 (main, May  9" failed the check in 1 of 40 runs). */
static int runtime_version_matches(char *shown, size_t size) {
    const unsigned long *hex = (const unsigned long *)dlsym(RTLD_DEFAULT, "Py_Version");
    if (hex != NULL) {
        unsigned long v = *hex;
        char major_minor[32];
        snprintf(shown, size, "%lu.%lu.%lu", (v >> 24) & 0xffUL, (v >> 16) & 0xffUL, (v >> 8) & 0xffUL);
        snprintf(major_minor, sizeof major_minor, "%lu.%lu", (v >> 24) & 0xffUL, (v >> 16) & 0xffUL);
        return strcmp(major_minor, MAGLEV_PY_VERSION) == 0;
    }
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
    const char *version = get_version ? get_version() : NULL;
    snprintf(shown, size, "%.20s", version ? version : "unknown");
    return version_matches(shown);
}

/* sudo-style safe path: the file and every parent folder up to "/" exist, are owned by root
 * or by the effective user, and are not writable by group or others.  Checked on the
 * symlink-free path (realpath), which is also what gets dlopen()ed. */
static int safe_path(const char *path, char *resolved, size_t size, char *why, size_t why_size) {
    char real[4096], part[4096];
    struct stat st;
    uid_t me = geteuid();
    if (realpath(path, real) == NULL) {
        snprintf(why, why_size, "%s: %s", path, strerror(errno));
        return 0;
    }
    snprintf(part, sizeof part, "%s", real);
    for (;;) {
        if (stat(part, &st) != 0) {
            snprintf(why, why_size, "%s: %s", part, strerror(errno));
            return 0;
        }
        if (st.st_uid != 0 && st.st_uid != me) {
            snprintf(why, why_size, "%s is owned by uid %u (neither root nor the current user)",
                     part, (unsigned)st.st_uid);
            return 0;
        }
        if (st.st_mode & (S_IWGRP | S_IWOTH)) {
            snprintf(why, why_size, "%s is writable by group or others (mode %o)", part,
                     (unsigned)(st.st_mode & 07777));
            return 0;
        }
        char *slash = strrchr(part, '/');
        if (slash == NULL || slash == part) {
            if (slash == part && part[1] != '\0') { part[1] = '\0'; continue; }   /* check "/" */
            break;
        }
        *slash = '\0';
    }
    snprintf(resolved, size, "%s", real);
    return 1;
}

/* dl_iterate_phdr callback: the path of a libpython3.X already mapped into the process. */
typedef struct { char path[4096]; } Mapped;
static int find_mapped(struct dl_phdr_info *info, size_t size, void *data) {
    (void)size;
    const char *base = info->dlpi_name ? strrchr(info->dlpi_name, '/') : NULL;
    if (base != NULL && strcmp(base + 1, MAGLEV_LIBPYTHON_SONAME) == 0) {
        snprintf(((Mapped *)data)->path, sizeof ((Mapped *)data)->path, "%s", info->dlpi_name);
        return 1;
    }
    return 0;
}

/* Make a Python runtime's symbols global; 0 on success, else the reasons are filled in. */
static int find_python(const HostLogger *cb, Reasons *why) {
    void *lib = NULL;
    /* (a) the interpreter of the host process (FMPy, libcosimpy, /usr/bin/python3) */
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL) return 0;
    /* (b) a libpython that something mapped with RTLD_LOCAL: promote it to the global scope */
    Mapped mapped = {{0}};
    if (dl_iterate_phdr(find_mapped, &mapped) && mapped.path[0])
        lib = dlopen(mapped.path, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD);
    /* (c) MAGLEV_LIBPYTHON */
    const char *env = getenv("MAGLEV_LIBPYTHON");
    if (lib == NULL && env != NULL && env[0] != '\0') {
        lib = dlopen(env, RTLD_NOW | RTLD_GLOBAL);
        if (lib == NULL) {
            add_reason(why, "MAGLEV_LIBPYTHON=%s: %s", env, dlerror());
            host_log(cb, fmi2Warning, "MAGLEV_LIBPYTHON=%s cannot be loaded; "
                     "trying %s", env, MAGLEV_LIBPYTHON_SONAME);
        }
    }
    /* (d) the soname through ld.so.cache / LD_LIBRARY_PATH */
    if (lib == NULL) {
        lib = dlopen(MAGLEV_LIBPYTHON_SONAME, RTLD_NOW | RTLD_GLOBAL);
        if (lib == NULL) add_reason(why, "%s: %s", MAGLEV_LIBPYTHON_SONAME, dlerror());
    }
    /* (e) the build interpreter's library, only at a path nobody else can have replaced */
    if (lib == NULL && MAGLEV_LIBPYTHON_BUILD[0] != '\0') {
        char resolved[4096], unsafe[4400];
        if (safe_path(MAGLEV_LIBPYTHON_BUILD, resolved, sizeof resolved, unsafe, sizeof unsafe)) {
            lib = dlopen(resolved, RTLD_NOW | RTLD_GLOBAL);
            if (lib == NULL) add_reason(why, "%s: %s", resolved, dlerror());
        } else {
            add_reason(why, "recorded build path skipped (%s)", unsafe);
            host_log(cb, fmi2Warning, "the Python runtime recorded at build time, %s, "
                     "is not used: %s", MAGLEV_LIBPYTHON_BUILD, unsafe);
        }
    }
    if (lib == NULL) return -1;
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") == NULL) {
        add_reason(why, "a libpython was loaded but exports no Py_IsInitialized");
        return -1;
    }
    return 0;
}

/* Load the bridge next to this library; NULL with the reason in why. */
static const MaglevBridge *load_bridge(Reasons *why) {
    Dl_info info;
    char path[4096];
    if (dladdr((void *)&find_python, &info) == 0 || info.dli_fname == NULL) {
        add_reason(why, "dladdr cannot name the FMU binary's own file");
        return NULL;
    }
    const char *slash = strrchr(info.dli_fname, '/');
    int dir_len = slash ? (int)(slash - info.dli_fname) : 1;
    snprintf(path, sizeof path, "%.*s/%s", dir_len, slash ? info.dli_fname : ".",
             MAGLEV_BRIDGE_FILE);
    void *h = dlopen(path, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
    if (h == NULL) {
        add_reason(why, "cannot load the bridge %s: %s", path, dlerror());
        return NULL;
    }
    MaglevBridgeEntry entry = (MaglevBridgeEntry)dlsym(h, MAGLEV_BRIDGE_ENTRY);
    const MaglevBridge *table = entry ? entry() : NULL;
    if (table == NULL || table->abi != MAGLEV_BRIDGE_ABI || table->size != sizeof(MaglevBridge)) {
        add_reason(why, "%s is not a bridge of this loader's version", path);
        return NULL;
    }
    return table;
}

/* The bridge, loaded at the first instantiation (`function`: fmi2Instantiate or
 * fmi3InstantiateCoSimulation, for the messages); NULL after logging why. */
static const MaglevBridge *the_bridge(const HostLogger *log, const char *function) {
    Reasons why = {{0}, 0};
    const MaglevBridge *bridge;
    pthread_mutex_lock(&g_lock);
    bridge = g_bridge;
    if (bridge == NULL) {
        if (find_python(log, &why) != 0) {
            pthread_mutex_unlock(&g_lock);
            host_log(log, fmi2Error,
                     "%s: no Python %s runtime found for the FMU %s (%s). Install "
                     "the Python %s shared library (e.g. Debian/Ubuntu: apt install libpython%s) "
                     "or set MAGLEV_LIBPYTHON to the path of a libpython%s.so.1.0",
                     function, MAGLEV_PY_VERSION, MAGLEV_MODEL_IDENTIFIER, why.text,
                     MAGLEV_PY_VERSION, MAGLEV_PY_VERSION, MAGLEV_PY_VERSION);
            return NULL;
        }
        char version[32];
        if (!runtime_version_matches(version, sizeof version)) {
            pthread_mutex_unlock(&g_lock);
            host_log(log, fmi2Error,
                     "%s: the FMU %s was built for Python %s but the Python runtime "
                     "of this process is %s; run the host with a Python %s interpreter (or, "
                     "for a C host, set MAGLEV_LIBPYTHON to a libpython%s.so.1.0)",
                     function, MAGLEV_MODEL_IDENTIFIER, MAGLEV_PY_VERSION, version,
                     MAGLEV_PY_VERSION, MAGLEV_PY_VERSION);
            return NULL;
        }
        bridge = load_bridge(&why);
        if (bridge == NULL) {
            pthread_mutex_unlock(&g_lock);
            host_log(log, fmi2Error, "%s: %s", function, why.text);
            return NULL;
        }
        g_bridge = bridge;
    }
    pthread_mutex_unlock(&g_lock);
    return bridge;
}

#ifdef MAGLEV_FMI3
#include "loader_fmi3.c"
#else
/* ------------------------------------------------------------------ the FMI 2.0 functions */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                     fmi2Boolean loggingOn) {
    HostLogger log = {functions, NULL, NULL, instanceName};
    const MaglevBridge *bridge = the_bridge(&log, "fmi2Instantiate");
    return bridge ? bridge->instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                        functions, visible, loggingOn)
                  : NULL;
}

/* A component exists only after the bridge was loaded, so g_bridge is set whenever c != NULL;
 * the checks only protect against hosts that pass NULL. */
#define BRIDGE_CALL(call) \
    do { if (c == NULL || g_bridge == NULL) return fmi2Error; return g_bridge->call; } while (0)

EXPORT void fmi2FreeInstance(fmi2Component c) {
    if (c != NULL && g_bridge != NULL) g_bridge->free_instance(c);
}
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                                      const fmi2String categories[]) {
    BRIDGE_CALL(set_debug_logging(c, loggingOn, n, categories));
}
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BRIDGE_CALL(setup_experiment(c, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                 stopTime));
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BRIDGE_CALL(enter_initialization_mode(c));
}
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BRIDGE_CALL(exit_initialization_mode(c));
}
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { BRIDGE_CALL(terminate(c)); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { BRIDGE_CALL(reset(c)); }
EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                              fmi2Real value[]) {
    BRIDGE_CALL(get_real(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Integer value[]) {
    BRIDGE_CALL(get_integer(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Boolean value[]) {
    BRIDGE_CALL(get_boolean(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                fmi2String value[]) {
    BRIDGE_CALL(get_string(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[]) {
    BRIDGE_CALL(set_real(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[]) {
    BRIDGE_CALL(set_integer(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[]) {
    BRIDGE_CALL(set_boolean(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[]) {
    BRIDGE_CALL(set_string(c, vr, nvr, value));
}
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BRIDGE_CALL(get_fmu_state(c, state));
}
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    BRIDGE_CALL(set_fmu_state(c, state));
}
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BRIDGE_CALL(free_fmu_state(c, state));
}
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    BRIDGE_CALL(serialized_fmu_state_size(c, state, size));
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                        size_t size) {
    BRIDGE_CALL(serialize_fmu_state(c, state, bytes, size));
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state) {
    BRIDGE_CALL(deserialize_fmu_state(c, bytes, size, state));
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                               size_t nu, const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    BRIDGE_CALL(unsupported(c, "fmi2GetDirectionalDerivative"));
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                              size_t nvr, const fmi2Integer order[],
                                              const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BRIDGE_CALL(unsupported(c, "fmi2SetRealInputDerivatives"));
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                               size_t nvr, const fmi2Integer order[],
                                               fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BRIDGE_CALL(unsupported(c, "fmi2GetRealOutputDerivatives"));
}
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BRIDGE_CALL(do_step(c, currentCommunicationPoint, communicationStepSize,
                        noSetFMUStatePriorToCurrentPoint));
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { BRIDGE_CALL(unsupported(c, "fmi2CancelStep")); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BRIDGE_CALL(get_status(c, s, value));
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BRIDGE_CALL(get_real_status(c, s, value));
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                       fmi2Integer *value) {
    BRIDGE_CALL(get_integer_status(c, s, value));
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                       fmi2Boolean *value) {
    BRIDGE_CALL(get_boolean_status(c, s, value));
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BRIDGE_CALL(get_string_status(c, s, value));
}

/* ---- Model Exchange entry points ----------------------------------------------------------
 * Our FMUs are co-simulation only (modelDescription.xml has no <ModelExchange>), and FMI 2.0
 * (section 2.3) requires these functions only of Model Exchange FMUs.  Some importers
 * (fmuloader) nevertheless resolve every fmi2 function when they load a binary; these stubs let
 * them load it and answer fmi2Error with a log line if one is called. */
EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BRIDGE_CALL(unsupported(c, "fmi2EnterEventMode (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, void *eventInfo) {
    (void)eventInfo;
    BRIDGE_CALL(unsupported(c, "fmi2NewDiscreteStates (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BRIDGE_CALL(unsupported(c, "fmi2EnterContinuousTimeMode (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                              fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                              fmi2Boolean *enterEventMode,
                                              fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    BRIDGE_CALL(unsupported(c, "fmi2CompletedIntegratorStep (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    BRIDGE_CALL(unsupported(c, "fmi2SetTime (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x, (void)nx;
    BRIDGE_CALL(unsupported(c, "fmi2SetContinuousStates (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives, (void)nx;
    BRIDGE_CALL(unsupported(c, "fmi2GetDerivatives (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators, (void)ni;
    BRIDGE_CALL(unsupported(c, "fmi2GetEventIndicators (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x, (void)nx;
    BRIDGE_CALL(unsupported(c, "fmi2GetContinuousStates (co-simulation FMU)"));
}
EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                                    size_t nx) {
    (void)x_nominal, (void)nx;
    BRIDGE_CALL(unsupported(c, "fmi2GetNominalsOfContinuousStates (co-simulation FMU)"));
}
#endif  /* MAGLEV_FMI3 */
