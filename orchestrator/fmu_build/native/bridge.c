/*
 * bridge.c - binaries/linux64/<modelIdentifier>.python.so: runs the FMU's Python slave
 * (a pythonfmu.Fmi2Slave subclass) behind the FMI 2.0 co-simulation interface.
 *
 * Built like a CPython extension module: compiled against Python.h, the C-API symbols left
 * undefined.  loader.c dlopen()s it only after a Python runtime's symbols are global.
 *
 * Python slave API (PythonFMU 0.7's): the class is constructed with the keywords
 * instance_name, resources, visible and fmi_error_status=True (the slave may raise instead of
 * logging: every exception becomes fmi2Error here); the methods setup_experiment,
 * enter_initialization_mode, exit_initialization_mode, do_step (truthy: fmi2OK, falsy:
 * fmi2Discard), terminate, get_/set_real/integer/boolean/string (lists of value references
 * and of values), _get_fmu_state/_set_fmu_state and the class's _fmu_state_to_bytes/
 * _fmu_state_from_bytes; log messages are LogMsg objects (msg, category, status) appended to
 * the instance's log_queue, forwarded to the host's logger after every call.  Packaging is
 * PythonFMU's: resources/slavemodule.txt names the module, resources/ goes on sys.path.
 *
 * The interpreter.  If the process has none yet (a C host), the bridge initializes one with
 * PyConfig: home = the prefix of the libpython actually loaded (the first parent folder p of
 * the library's folder with p/lib/python3.X/os.py), unless PYTHONHOME is set, so the runtime
 * takes its own standard library whatever python3 is first on PATH.  It is initialized once
 * per process, the GIL is released at once (PyEval_SaveThread) and every call runs between
 * PyGILState_Ensure and PyGILState_Release, from whatever thread the host uses.
 *
 * Py_Finalize is never called, on purpose.  At process exit it would run in an exit handler
 * after (or before, the order is not ours to choose) other libraries' destructors - C++
 * statics of scipy, numba's LLVM, the host's own - and tear down objects those still use;
 * numpy and other extension modules cannot be initialized again in the same process, so
 * finalizing at the last fmi2FreeInstance would make the next fmi2Instantiate fail.  The
 * operating system reclaims the interpreter's memory at exit.  (PythonFMU 0.7 finalizes from
 * a C++ static destructor, and its library destructor then assigns to that already destroyed
 * std::shared_ptr: a write into freed heap memory at every exit, the cause of the intermittent
 * "corrupted double-linked list" aborts; see docs/native_wrapper.md.)  Consequence: Python
 * atexit functions of the slave do not run in a C host.
 *
 * The FMI 2.0 state machine (standard section 4.2.4) is enforced here: a call that is not
 * allowed in the current state returns fmi2Error with a log line and changes nothing; so does
 * fmi2DoStep whose currentCommunicationPoint is not the end of the previous step (relative
 * tolerance 1e-9 of max(1, |t|)), for the first step the start time of fmi2SetupExperiment
 * (0 without it), after fmi2SetFMUstate the point of that state; and so do the arguments the
 * standard allows to be wrong: NULL arrays with nvr > 0, NULL pointers of the FMU-state and
 * status functions, non-finite time points and steps <= 0, another GUID than that of the FMU's
 * own modelDescription.xml (fmi2Instantiate returns NULL).  FMU states carry the model
 * identifier and GUID of their FMU, in memory and in the serialized bytes; another FMU's state
 * or malformed bytes are refused (see the FMU-state section below).  A Python exception in any call is logged (message and traceback, status
 * fmi2Error) and the call returns fmi2Error, never fmi2Fatal.  After an exception in a call
 * that advances the model (fmi2SetupExperiment, fmi2Enter/ExitInitializationMode, fmi2DoStep,
 * fmi2Terminate, fmi2Reset, fmi2SetFMUstate) the instance is in the Error state, where only
 * getters, the FMU-state functions, fmi2Reset and fmi2FreeInstance are allowed; an exception
 * in a getter or setter is the slave refusing the call (it changed nothing) and the state
 * stays, so that e.g. a refused fixed parameter does not end the simulation.  do_step
 * returning a falsy value gives fmi2Discard and the StepFailed state, in which only getters,
 * status queries, fmi2Terminate, fmi2Reset, fmi2FreeInstance and fmi2SetFMUstate are
 * allowed (see b_do_step); fmi2GetBooleanStatus(fmi2Terminated) is then true, as in PythonFMU.
 *
 * Logging: warnings and errors are always forwarded to the host; messages with status OK are
 * forwarded only with loggingOn (fmi2Instantiate / fmi2SetDebugLogging) and, if categories
 * were given, only for those categories.
 *
 * Compile-time definition: MAGLEV_MODEL_IDENTIFIER (the class of that name is the slave when
 * the module has no FMU_SLAVE_CLASS attribute).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "maglev_fmi2.h"
#include "fmi_log_escape.h"

#ifndef MAGLEV_MODEL_IDENTIFIER
#error "MAGLEV_MODEL_IDENTIFIER must be defined"
#endif

#define STR2(x) #x
#define STR(x) STR2(x)
#define PY_MAJOR_MINOR STR(PY_MAJOR_VERSION) "." STR(PY_MINOR_VERSION)

/* ------------------------------------------------------------------ states (FMI 2.0, 4.2.4) */
/* The state machine (states, the calls each allows, the state after a successful call) is
 * declared once, in models/maglev_fmi/states.py, which the Python slave reads too; this header
 * is generated from it (a test compares them). */
#include "fmi_states.h"

/* ------------------------------------------------------------------ the slave's methods */
enum {
    M_SETUP, M_ENTER, M_EXIT, M_STEP, M_TERMINATE, M_GET_R, M_GET_I, M_GET_B, M_GET_S, M_SET_R,
    M_SET_I, M_SET_B, M_SET_S, M_GET_STATE, M_SET_STATE, M_C_STEP, M_C_PULL, M_C_PUSH, M_C_EVENT,
    N_METHODS
};
static const char *const METHOD_NAMES[N_METHODS] = {
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
    "terminate", "get_real", "get_integer", "get_boolean", "get_string", "set_real",
    "set_integer", "set_boolean", "set_string", "_get_fmu_state", "_set_fmu_state",
    "_compiled_step", "_compiled_pull", "_compiled_push", "_compiled_event"};

/* The compiled step path (docs/native_wrapper.md, maglev_fmi/compiled.py).  After a successful
 * fmi2ExitInitializationMode the slave may hand over a C entry compiled from its step kernel,
 * the table of the arrays it works on, and two float64 buffers holding its Real inputs and
 * outputs.  Then fmi2SetReal of inputs only, fmi2GetReal of inputs and outputs only and
 * fmi2DoStep with the step size the Python do_step last accepted are served here without the
 * interpreter; every other call takes the Python path, with the buffers copied into the
 * slave's variables first (_compiled_pull, when a fast call has changed them) and back after
 * it (_compiled_push, which may end the compiled path).  MAGLEV_FMI_COMPILED=0 in the
 * environment keeps every call on the Python path. */
typedef int64_t (*CompiledEntry)(double t, double h, void **arrays, int64_t *sizes);
enum { C_DONE = 1, C_DEFER = 2 };   /* maglev_fmi.compiled: DONE, DEFER; others: _compiled_event */
typedef struct {
    int active;
    int behind;          /* the buffers are newer than the slave's variables */
    CompiledEntry entry;
    void **table;
    int64_t *sizes;
    double *in, *out;
    int32_t *slot;       /* value reference -> i >= 0: input i; -2 - j: output j; -1: neither */
    size_t n_slot;
    double h_ok;         /* the step size the Python do_step last accepted (NaN: none yet) */
} Compiled;

/* Value-reference lists are built once per distinct list and reused: a master asks for the
 * same references at every step.  (The slave must not modify the list it is given; PythonFMU's
 * own methods and maglev_fmi's do not.)  Four lists per access kind, replaced round-robin. */
#define VR_CACHE 4
enum { K_GET_R, K_GET_I, K_GET_B, K_GET_S, K_SET_R, K_SET_I, K_SET_B, K_SET_S, N_KINDS };
typedef struct {
    size_t n;
    fmi2ValueReference *vr;
    PyObject *list;
} VrEntry;

/* Our own copy of the host's callbacks (the standard's struct has const members): FMI 2.0's
 * logger, or (fmi3 set) FMI 3.0's logMessage. */
typedef struct {
    fmi2CallbackLogger logger;
    fmi3LogMessageCallback log3;
    fmi2ComponentEnvironment env;
    int fmi3;
    int int64;           /* an FMI 3.0 call of fmi3Get/SetInt64 is running (for its name) */
} Callbacks;

#define INSTANCE_MAGIC 0x4d474c56u /* "MGLV" */
typedef struct {
    unsigned magic;
    char *name;          /* instance name */
    char *resources;     /* file-system path of the resources folder */
    int visible;
    Callbacks cb;
    int logging_on;
    char **categories;   /* fmi2SetDebugLogging categories (NULL: all) */
    size_t n_categories;
    char *guid;          /* the FMU's GUID (its modelDescription.xml), checked at instantiation */
    int state;
    double start_time;   /* fmi2SetupExperiment's startTime (0 without the call) */
    int check_point;     /* 1: the next doStep must start at next_point */
    int first_step;      /* next_point is the start time (for the message) */
    double next_point;
    double last_successful;
    int wants_terminate;
    PyObject *cls, *obj, *queue;
    PyObject *methods[N_METHODS];
    VrEntry cache[N_KINDS][VR_CACHE];
    unsigned cache_next[N_KINDS];
    PyObject *strings;   /* keeps the strings of the last fmi2GetString alive */
    fmi3ValueReference *enum_vr;   /* value references of the Enumerations, sorted (FMI 3.0:
                                    * fmi3Get/SetInt64; every other integer is an Int32) */
    size_t n_enum;
    long long time_vr;   /* FMI 3.0: value reference of the independent variable time, or -1 */
    Compiled fast;       /* the compiled step path (above) */
    int fast_reported;   /* MAGLEV_FMI_COMPILED=0 was logged */
} Instance;

#define STATE_MAGIC 0x4d475332u
#define ID_SIZE 64           /* model identifier and GUID fields of a state, NUL-padded */
typedef struct {
    unsigned magic;
    int machine;         /* our state when it was taken */
    int check_point;     /* whether next_point is known */
    double next_point;   /* the communication point the next step must start at */
    char model[ID_SIZE]; /* the FMU it belongs to: model identifier and GUID */
    char guid[ID_SIZE];
    PyObject *py;        /* what _get_fmu_state returned */
} FmuState;

/* Serialized FMU state: a header of SER_HEADER bytes, then the slave's _fmu_state_to_bytes:
 *   0 "MGS2"   4 uint32 header size (152)   8 int32 machine state   12 int32 check_point
 *  16 double next_point   24 char[64] model identifier   88 char[64] GUID (NUL-padded)   */
#define SER_MAGIC "MGS2"
#define SER_HEADER 152u

/* interned attribute names of LogMsg */
static PyObject *s_msg, *s_category, *s_status;

/* The one lock of the process around the interpreter's initialization.  Every FMU carries its
 * own copy of this bridge, so a static mutex per copy does not serialize two FMUs instantiated
 * at once by two threads of a C host (two Py_InitializeFromConfig would race).  The loader
 * dlopen()s every bridge with RTLD_GLOBAL (and RTLD_NODELETE), so this exported mutex of the
 * first bridge loaded into the process is what dlsym(RTLD_DEFAULT, ...) returns to every copy,
 * of every FMU, for the life of the process: the global scope is searched in load order and a
 * bridge is never unloaded.  See docs/native_wrapper.md. */
__attribute__((visibility("default"))) pthread_mutex_t maglev_python_init_lock_v1 =
    PTHREAD_MUTEX_INITIALIZER;

static pthread_mutex_t *python_init_lock(void) {
    pthread_mutex_t *lock = (pthread_mutex_t *)dlsym(RTLD_DEFAULT, "maglev_python_init_lock_v1");
    return lock ? lock : &maglev_python_init_lock_v1;   /* a host that loaded us RTLD_LOCAL */
}

/* ------------------------------------------------------------------ logging */
static int category_enabled(const Instance *in, const char *category) {
    if (in->n_categories == 0) return 1;
    for (size_t i = 0; i < in->n_categories; i++)
        if (strcmp(in->categories[i], "logAll") == 0 ||
            (category && strcmp(in->categories[i], category) == 0))
            return 1;
    return 0;
}

/* The FMI 3.0 name of each FMI 2.0 name that messages of the wrapper and of the slave use,
 * longest first where one is the beginning of another. */
static const char *const FMI3_NAMES[][2] = {
    {"fmi2Instantiate", "fmi3InstantiateCoSimulation"},
    {"fmi2SetupExperiment", "fmi3EnterInitializationMode"},
    {"fmi2EnterInitializationMode", "fmi3EnterInitializationMode"},
    {"fmi2ExitInitializationMode", "fmi3ExitInitializationMode"},
    {"fmi2DoStep", "fmi3DoStep"}, {"fmi2Terminate", "fmi3Terminate"}, {"fmi2Reset", "fmi3Reset"},
    {"fmi2FreeInstance", "fmi3FreeInstance"}, {"fmi2SetDebugLogging", "fmi3SetDebugLogging"},
    {"fmi2GetReal", "fmi3GetFloat64"}, {"fmi2SetReal", "fmi3SetFloat64"},
    {"fmi2GetInteger", NULL}, {"fmi2SetInteger", NULL},      /* Int32 or Int64: see fmi3_name */
    {"fmi2GetBoolean", "fmi3GetBoolean"}, {"fmi2SetBoolean", "fmi3SetBoolean"},
    {"fmi2GetString", "fmi3GetString"}, {"fmi2SetString", "fmi3SetString"},
    {"fmi2GetFMUstate", "fmi3GetFMUState"}, {"fmi2SetFMUstate", "fmi3SetFMUState"},
    {"fmi2FreeFMUstate", "fmi3FreeFMUState"},
    {"fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize"},
    {"fmi2SerializeFMUstate", "fmi3SerializeFMUState"},
    {"fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState"},
    {"fmuGUID", "instantiationToken"}, {"fmuResourceLocation", "resourcePath"},
    {"fmi2OK", "fmi3OK"}, {"fmi2Warning", "fmi3Warning"}, {"fmi2Discard", "fmi3Discard"},
    {"fmi2Error", "fmi3Error"}, {"fmi2Fatal", "fmi3Fatal"},
};

static const char *fmi3_name(const Callbacks *cb, size_t i) {
    if (FMI3_NAMES[i][1] != NULL) return FMI3_NAMES[i][1];
    int set = FMI3_NAMES[i][0][4] == 'S';
    return cb->int64 ? (set ? "fmi3SetInt64" : "fmi3GetInt64") : (set ? "fmi3SetInt32" : "fmi3GetInt32");
}

/* text with every FMI 2.0 name of FMI3_NAMES replaced by its FMI 3.0 name (malloc'ed; NULL
 * if out of memory): an FMI 3.0 instance's messages name the functions its host called. */
static char *as_fmi3_text(const Callbacks *cb, const char *text) {
    size_t n = strlen(text), size = n + 1;
    for (const char *p = strstr(text, "fm"); p != NULL; p = strstr(p + 1, "fm")) size += 16;
    char *out = malloc(size), *o = out;
    if (out == NULL) return NULL;
    for (size_t i = 0; i < n;) {
        size_t k = 0, len = 0;
        if (text[i] == 'f')
            for (k = 0; k < sizeof FMI3_NAMES / sizeof FMI3_NAMES[0]; k++) {
                len = strlen(FMI3_NAMES[k][0]);
                if (strncmp(text + i, FMI3_NAMES[k][0], len) == 0) break;
            }
        if (text[i] == 'f' && k < sizeof FMI3_NAMES / sizeof FMI3_NAMES[0]) {
            const char *name = fmi3_name(cb, k);
            size_t m = strlen(name);
            memcpy(o, name, m);
            o += m;
            i += len;
        } else {
            *o++ = text[i++];
        }
    }
    *o = '\0';
    return out;
}

/* Send one message: FMI 2.0 escaped by fmi_log_escape ('#' and '%' doubled); FMI 3.0 as plain
 * text (its logMessage takes no format and no variable references) with FMI 3.0 names. */
static void emit(const Callbacks *cb, const char *instance, fmi2Status status,
                 const char *category, const char *text) {
    if (cb->fmi3) {
        if (cb->log3 == NULL) return;
        char *plain = as_fmi3_text(cb, text);
        cb->log3(cb->env, status > fmi2Fatal ? fmi3Error : (fmi3Status)status,
                 category ? category : "", plain ? plain : text);
        free(plain);
        return;
    }
    if (cb->logger == NULL) return;
    size_t size = fmi_log_escaped_size(text);
    char *escaped = malloc(size);
    if (escaped == NULL) return;
    fmi_log_escape(text, escaped, size);
    cb->logger(cb->env, instance ? instance : "", status, category ? category : "", escaped);
    free(escaped);
}

static const char *default_category(fmi2Status status) {
    switch (status) {
    case fmi2OK: return "logAll";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    default: return "logStatusFatal";
    }
}

static void log_status(const Instance *in, fmi2Status status, const char *category,
                       const char *text) {
    if (status < fmi2Warning && !(in->logging_on && category_enabled(in, category))) return;
    emit(&in->cb, in->name, status, category ? category : default_category(status), text);
}

static void logf_status(const Instance *in, fmi2Status status, const char *fmt, ...) {
    char text[2048];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    log_status(in, status, NULL, text);
}

/* Forward the slave's queued LogMsg objects and empty the queue (GIL held). */
static void drain_log(Instance *in) {
    PyObject *q = in->queue;
    if (q == NULL || !PyList_Check(q) || PyList_GET_SIZE(q) == 0) return;
    PyObject *exc_type, *exc_value, *exc_tb;
    PyErr_Fetch(&exc_type, &exc_value, &exc_tb);   /* keep a pending exception */
    Py_ssize_t n = PyList_GET_SIZE(q);
    for (Py_ssize_t i = 0; i < n && i < PyList_GET_SIZE(q); i++) {
        PyObject *item = PyList_GET_ITEM(q, i);
        PyObject *msg = PyObject_GetAttr(item, s_msg);
        PyObject *cat = PyObject_GetAttr(item, s_category);
        PyObject *st = PyObject_GetAttr(item, s_status);
        const char *text = msg ? PyUnicode_AsUTF8(msg) : NULL;
        const char *category = (cat && PyUnicode_Check(cat)) ? PyUnicode_AsUTF8(cat) : NULL;
        long status = st ? PyLong_AsLong(st) : (long)fmi2Error;
        PyErr_Clear();
        if (status < fmi2OK || status > fmi2Pending) status = fmi2Error;
        log_status(in, (fmi2Status)status, category, text ? text : "(unreadable log message)");
        Py_XDECREF(msg);
        Py_XDECREF(cat);
        Py_XDECREF(st);
    }
    if (PyList_SetSlice(q, 0, n, NULL) != 0) PyErr_Clear();
    PyErr_Restore(exc_type, exc_value, exc_tb);
}

/* The pending exception formatted with its traceback; malloc'ed, never NULL. */
static char *format_exception(void) {
    PyObject *type, *value, *tb, *text = NULL;
    PyErr_Fetch(&type, &value, &tb);
    if (type == NULL) return strdup("unknown error (no Python exception set)");
    PyErr_NormalizeException(&type, &value, &tb);
    if (tb != NULL && value != NULL) PyException_SetTraceback(value, tb);
    PyObject *module = PyImport_ImportModule("traceback");
    if (module != NULL) {
        PyObject *lines = PyObject_CallMethod(module, "format_exception", "OOO", type,
                                              value ? value : Py_None, tb ? tb : Py_None);
        if (lines != NULL) {
            PyObject *empty = PyUnicode_FromString("");
            if (empty) text = PyUnicode_Join(empty, lines);
            Py_XDECREF(empty);
            Py_DECREF(lines);
        }
        Py_DECREF(module);
    }
    if (text == NULL) {
        PyErr_Clear();
        text = PyObject_Str(value ? value : type);
    }
    const char *utf8 = text ? PyUnicode_AsUTF8(text) : NULL;
    char *out = strdup(utf8 ? utf8 : "unprintable Python exception");
    PyErr_Clear();
    Py_XDECREF(text);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    return out ? out : strdup("?");
}

/* A Python exception in `function`: the slave's messages first, then the exception with its
 * traceback.  to_error_state: a call that advances the model (lifecycle, doStep, restoring a
 * state) leaves it in an unknown condition, so the instance enters the Error state; a getter,
 * setter or FMU-state query that raised is a refusal by the slave (maglev_fmi raises only
 * after it changed nothing), so the state stays. */
static fmi2Status python_error_in(Instance *in, const char *function, int to_error_state) {
    drain_log(in);
    char *text = format_exception();
    /* first line: the exception itself ("Type: message", the last line of the traceback),
     * so that a host that shows one line (our master, a sweep table) shows the reason */
    size_t len = strlen(text);
    while (len > 0 && (text[len - 1] == '\n' || text[len - 1] == '\r')) len--;
    size_t start = len;
    while (start > 0 && text[start - 1] != '\n') start--;
    size_t n = 2 * len + strlen(function) + 96;
    char *message = malloc(n);
    if (message) {
        snprintf(message, n, "%s: %.*s%s\n%s", function, (int)(len - start), text + start,
                 to_error_state ? " (the instance is now in the Error state)" : "", text);
        log_status(in, fmi2Error, "logStatusError", message);
    }
    free(message);
    free(text);
    if (to_error_state) in->state = ST_ERROR;
    return fmi2Error;
}
#define python_error(in, function) python_error_in((in), (function), 0)
#define python_error_state(in, function) python_error_in((in), (function), 1)

/* ------------------------------------------------------------------ the interpreter */
/* The prefix of the libpython this process uses: the first parent p of the library's folder
 * that holds p/lib/python3.X/os.py.  0 if none is found (then Python's own search applies). */
static int runtime_home(char *home, size_t size) {
    Dl_info info;
    char path[4096], probe[4200];
    struct stat st;
    if (dladdr((void *)&Py_IsInitialized, &info) == 0 || info.dli_fname == NULL) return 0;
    if (realpath(info.dli_fname, path) == NULL) return 0;
    for (;;) {
        char *slash = strrchr(path, '/');
        if (slash == NULL) return 0;
        *slash = '\0';            /* path is now the parent folder */
        snprintf(probe, sizeof probe, "%s/lib/python" PY_MAJOR_MINOR "/os.py", path);
        if (stat(probe, &st) == 0) {
            snprintf(home, size, "%s", path[0] ? path : "/");
            return 1;
        }
        if (path[0] == '\0') return 0;
    }
}

/* Initialize Python once per process if nobody has; 0 on success. */
static int ensure_interpreter(char *why, size_t why_size) {
    int rc = 0;
    pthread_mutex_t *lock = python_init_lock();
    pthread_mutex_lock(lock);
    if (!Py_IsInitialized()) {
        PyConfig config;
        PyStatus status;
        char home[4096];
        PyConfig_InitPythonConfig(&config);
        config.install_signal_handlers = 0;  /* the host owns SIGINT & co. */
        config.parse_argv = 0;
        status = PyStatus_Ok();
        const char *user_home = getenv("PYTHONHOME");
        if ((user_home == NULL || user_home[0] == '\0') && runtime_home(home, sizeof home))
            status = PyConfig_SetBytesString(&config, &config.home, home);
        if (!PyStatus_Exception(status)) status = Py_InitializeFromConfig(&config);
        PyConfig_Clear(&config);
        if (PyStatus_Exception(status)) {
            snprintf(why, why_size, "the Python runtime cannot start: %s%s%s",
                     status.func ? status.func : "", status.func ? ": " : "",
                     status.err_msg ? status.err_msg : "unknown error");
            rc = -1;
        } else {
            PyEval_SaveThread();           /* release the GIL; calls take it with PyGILState */
        }
    }
    pthread_mutex_unlock(lock);
    return rc;
}

/* ------------------------------------------------------------------ helpers (GIL held) */
static char *str_dup(const char *s) { return s ? strdup(s) : NULL; }

/* file:///a%20b/resources -> /a b/resources (also file:/x, file://localhost/x, a plain path) */
static char *uri_to_path(const char *uri) {
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:/", 6) == 0) {
        p += 5;
    }
    size_t n = strlen(p);
    char *out = malloc(n + 1), *o = out;
    if (out == NULL) return NULL;
    for (size_t i = 0; i < n; i++) {
        int hi, lo;
        if (p[i] == '%' && i + 2 < n + 1 && sscanf(p + i + 1, "%1x%1x", &hi, &lo) == 2) {
            *o++ = (char)(hi * 16 + lo);
            i += 2;
        } else {
            *o++ = p[i];
        }
    }
    *o = '\0';
    while (o > out + 1 && o[-1] == '/') *--o = '\0';
    return out;
}

static int read_module_name(const char *resources, char *name, size_t size) {
    char path[4200];
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    FILE *f = fopen(path, "r");
    if (f == NULL) return 0;
    if (fgets(name, (int)size, f) == NULL) name[0] = '\0';
    fclose(f);
    size_t n = strlen(name);
    while (n > 0 && (name[n - 1] == '\n' || name[n - 1] == '\r' || name[n - 1] == ' ')) name[--n] = '\0';
    return n > 0;
}

/* The GUID of the FMU whose resources folder is `resources` (fmi2Instantiate's fmuGUID must
 * match it): the line of <resources>/guid.txt (written by the build; hosts such as FMPy's
 * simulate_fmu extract no modelDescription.xml), else the guid attribute of the root element of
 * <resources>/../modelDescription.xml.  Malloc'ed, or NULL if neither can be read. */
static char *own_guid(const char *resources) {
    char path[4200], head[65536];
    snprintf(path, sizeof path, "%s/guid.txt", resources);
    FILE *f = fopen(path, "rb");
    if (f != NULL) {
        size_t n = fread(head, 1, 255, f);
        fclose(f);
        while (n > 0 && (head[n - 1] == '\n' || head[n - 1] == '\r' || head[n - 1] == ' ')) n--;
        head[n] = '\0';
        if (n > 0) return strdup(head);
    }
    const char *slash = strrchr(resources, '/');
    int dir_len = slash ? (int)(slash - resources) : 0;
    snprintf(path, sizeof path, "%.*s/modelDescription.xml", dir_len, slash ? resources : ".");
    f = fopen(path, "rb");
    if (f == NULL) return NULL;
    size_t n = fread(head, 1, sizeof head - 1, f);
    fclose(f);
    head[n] = '\0';
    const char *root = strstr(head, "<fmiModelDescription");
    const char *end = root ? strchr(root, '>') : NULL;
    for (const char *p = root; p != NULL && end != NULL && p < end; p++) {
        if ((p[0] == ' ' || p[0] == '\t' || p[0] == '\n' || p[0] == '\r') &&
            strncmp(p + 1, "guid=\"", 6) == 0) {
            const char *value = p + 7, *close = strchr(value, '"');
            if (close == NULL || close > end) return NULL;
            char *out = malloc((size_t)(close - value) + 1);
            if (out == NULL) return NULL;
            memcpy(out, value, (size_t)(close - value));
            out[close - value] = '\0';
            return out;
        }
    }
    return NULL;
}

/* The slave class of the module: FMU_SLAVE_CLASS (a class or the name of one), else the class
 * named like the model identifier, else PythonFMU's rule: the class in the module's namespace
 * with Fmi2Slave deepest in its MRO.  New reference or NULL (no exception set if not found). */
static PyObject *find_slave_class(PyObject *module) {
    PyObject *cls = PyObject_GetAttrString(module, "FMU_SLAVE_CLASS");
    if (cls != NULL && PyUnicode_Check(cls)) {
        PyObject *named = PyObject_GetAttr(module, cls);
        Py_DECREF(cls);
        cls = named;
    }
    if (cls != NULL && PyType_Check(cls)) return cls;
    Py_XDECREF(cls);
    PyErr_Clear();
    cls = PyObject_GetAttrString(module, MAGLEV_MODEL_IDENTIFIER);
    if (cls != NULL && PyType_Check(cls)) return cls;
    Py_XDECREF(cls);
    PyErr_Clear();
    PyObject *dict = PyModule_GetDict(module), *key, *value, *best = NULL;
    Py_ssize_t pos = 0, best_depth = 0;
    while (dict != NULL && PyDict_Next(dict, &pos, &key, &value)) {
        if (!PyType_Check(value)) continue;
        PyObject *mro = ((PyTypeObject *)value)->tp_mro;
        if (mro == NULL || !PyTuple_Check(mro)) continue;
        for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(mro); i++) {
            PyTypeObject *t = (PyTypeObject *)PyTuple_GET_ITEM(mro, i);
            const char *dot = strrchr(t->tp_name, '.');
            if (strcmp(dot ? dot + 1 : t->tp_name, "Fmi2Slave") == 0 && i > best_depth) {
                best_depth = i;
                best = value;
            }
        }
    }
    Py_XINCREF(best);
    return best;
}

static void compiled_off(Instance *in);

static void clear_python_instance(Instance *in) {
    compiled_off(in);                   /* the buffers belong to the Python instance */
    for (int m = 0; m < N_METHODS; m++) Py_CLEAR(in->methods[m]);
    for (int k = 0; k < N_KINDS; k++)
        for (int j = 0; j < VR_CACHE; j++) {
            Py_CLEAR(in->cache[k][j].list);
            free(in->cache[k][j].vr);
            in->cache[k][j].vr = NULL;
            in->cache[k][j].n = 0;
        }
    Py_CLEAR(in->strings);
    Py_CLEAR(in->queue);
    Py_CLEAR(in->obj);
}

static int compare_vr(const void *a, const void *b) {
    fmi3ValueReference x = *(const fmi3ValueReference *)a, y = *(const fmi3ValueReference *)b;
    return (x > y) - (x < y);
}

/* The value references of the slave's Enumerations (its _enumeration_references(), if it has
 * one; maglev_fmi.ModelSlave does), sorted into in->enum_vr.  -1 with an exception set. */
static int read_enumerations(Instance *in) {
    free(in->enum_vr);
    in->enum_vr = NULL;
    in->n_enum = 0;
    in->time_vr = -1;
    if (PyObject_HasAttrString(in->obj, "_time_reference")) {
        PyObject *t = PyObject_CallMethod(in->obj, "_time_reference", NULL);
        in->time_vr = t ? PyLong_AsLongLong(t) : -1;
        Py_XDECREF(t);
        if (PyErr_Occurred()) return -1;
    }
    if (!PyObject_HasAttrString(in->obj, "_enumeration_references")) return 0;
    PyObject *r = PyObject_CallMethod(in->obj, "_enumeration_references", NULL);
    PyObject *seq = r ? PySequence_Fast(r, "_enumeration_references must return a sequence") : NULL;
    Py_XDECREF(r);
    if (seq == NULL) return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    in->enum_vr = malloc((size_t)(n ? n : 1) * sizeof *in->enum_vr);
    if (in->enum_vr == NULL) { Py_DECREF(seq); PyErr_NoMemory(); return -1; }
    for (Py_ssize_t i = 0; i < n; i++) {
        unsigned long v = PyLong_AsUnsignedLong(PySequence_Fast_GET_ITEM(seq, i));
        if (PyErr_Occurred()) { Py_DECREF(seq); return -1; }
        in->enum_vr[i] = (fmi3ValueReference)v;
    }
    Py_DECREF(seq);
    in->n_enum = (size_t)n;
    qsort(in->enum_vr, in->n_enum, sizeof *in->enum_vr, compare_vr);
    return 0;
}

/* cls(instance_name=..., resources=..., visible=..., fmi_error_status=True), its log queue
 * and its bound methods.  -1 with a Python exception set on failure. */
static int create_python_instance(Instance *in) {
    PyObject *kwargs = Py_BuildValue("{s:s,s:N,s:O,s:O}", "instance_name", in->name, "resources",
                                     PyUnicode_DecodeFSDefault(in->resources), "visible",
                                     in->visible ? Py_True : Py_False, "fmi_error_status",
                                     Py_True);
    if (kwargs == NULL) return -1;
    PyObject *args = PyTuple_New(0);
    in->obj = args ? PyObject_Call(in->cls, args, kwargs) : NULL;
    Py_XDECREF(args);
    Py_DECREF(kwargs);
    if (in->obj == NULL) return -1;
    in->queue = PyObject_GetAttrString(in->obj, "log_queue");
    if (in->queue == NULL) {
        PyErr_Clear();
        in->queue = PyObject_CallMethod(in->obj, "_get_log_queue", NULL);
        if (in->queue == NULL) PyErr_Clear();
    }
    for (int m = 0; m < N_METHODS; m++) {
        in->methods[m] = PyObject_GetAttrString(in->obj, METHOD_NAMES[m]);
        if (in->methods[m] == NULL) PyErr_Clear();  /* reported when the method is needed */
    }
    drain_log(in);
    return read_enumerations(in);
}

/* Call a bound method with n arguments (vectorcall, no tuple).  NULL: exception set. */
static PyObject *call_method(Instance *in, int m, PyObject *const *args, size_t n) {
    PyObject *method = in->methods[m];
    if (method == NULL) {
        PyErr_Format(PyExc_AttributeError, "the slave %s has no method %s",
                     in->obj ? Py_TYPE(in->obj)->tp_name : "(not created)", METHOD_NAMES[m]);
        return NULL;
    }
    return PyObject_Vectorcall(method, args, n, NULL);
}

/* ------------------------------------------------------------------ the compiled step path */
static void compiled_off(Instance *in) {
    free(in->fast.slot);
    memset(&in->fast, 0, sizeof in->fast);
    in->fast.h_ok = NAN;
}

static int compiled_switched_off(void) {
    const char *v = getenv("MAGLEV_FMI_COMPILED");
    return v != NULL && strcmp(v, "0") == 0;
}

/* Fill the slot table from the lists of input and output value references; -1 with an
 * exception set. */
static int compiled_slots(Instance *in, PyObject *in_vrs, PyObject *out_vrs) {
    PyObject *lists[2] = {PySequence_Fast(in_vrs, "input value references"),
                          PySequence_Fast(out_vrs, "output value references")};
    int rc = -1;
    if (lists[0] == NULL || lists[1] == NULL) goto done;
    size_t top = 0;
    for (int l = 0; l < 2; l++)
        for (Py_ssize_t i = 0; i < PySequence_Fast_GET_SIZE(lists[l]); i++) {
            unsigned long v = PyLong_AsUnsignedLong(PySequence_Fast_GET_ITEM(lists[l], i));
            if (PyErr_Occurred()) goto done;
            if (v + 1 > top) top = v + 1;
        }
    in->fast.slot = malloc((top ? top : 1) * sizeof *in->fast.slot);
    if (in->fast.slot == NULL) { PyErr_NoMemory(); goto done; }
    for (size_t i = 0; i < top; i++) in->fast.slot[i] = -1;
    in->fast.n_slot = top;
    for (int l = 0; l < 2; l++)
        for (Py_ssize_t i = 0; i < PySequence_Fast_GET_SIZE(lists[l]); i++) {
            unsigned long v = PyLong_AsUnsignedLong(PySequence_Fast_GET_ITEM(lists[l], i));
            in->fast.slot[v] = l == 0 ? (int32_t)i : (int32_t)(-2 - i);
        }
    rc = 0;
done:
    Py_XDECREF(lists[0]);
    Py_XDECREF(lists[1]);
    return rc;
}

/* After a successful fmi2ExitInitializationMode (GIL held): take the slave's compiled step, if
 * it has one.  A failure here only leaves the Python path (logged as a warning). */
static void compiled_on(Instance *in) {
    compiled_off(in);
    if (compiled_switched_off()) {
        if (!in->fast_reported)
            log_status(in, fmi2OK, NULL, "MAGLEV_FMI_COMPILED=0: every fmi2DoStep takes the Python path");
        in->fast_reported = 1;
        return;
    }
    if (in->methods[M_C_STEP] == NULL) return;     /* not a maglev_fmi slave: Python only */
    PyObject *r = call_method(in, M_C_STEP, NULL, 0);
    unsigned long long entry = 0, table = 0, sizes = 0, inb = 0, outb = 0;
    PyObject *in_vrs = NULL, *out_vrs = NULL;
    if (r != NULL && r != Py_None &&
        PyArg_ParseTuple(r, "KKKKOKO", &entry, &table, &sizes, &inb, &in_vrs, &outb, &out_vrs) &&
        compiled_slots(in, in_vrs, out_vrs) == 0 && entry && table && sizes && inb && outb) {
        in->fast.entry = (CompiledEntry)(uintptr_t)entry;
        in->fast.table = (void **)(uintptr_t)table;
        in->fast.sizes = (int64_t *)(uintptr_t)sizes;
        in->fast.in = (double *)(uintptr_t)inb;
        in->fast.out = (double *)(uintptr_t)outb;
        in->fast.active = 1;
    } else if (PyErr_Occurred()) {
        char *text = format_exception();
        logf_status(in, fmi2Warning, "fmi2ExitInitializationMode: the compiled step path is not "
                    "available, fmi2DoStep takes the Python path: %s", text ? text : "(no message)");
        free(text);
        compiled_off(in);
    }
    Py_XDECREF(r);
}

/* Before a Python call: the buffers into the slave's variables, if a fast call changed them.
 * -1 (logged, the compiled path ended) if that failed. */
static int compiled_pull(Instance *in, const char *function) {
    if (!in->fast.active || !in->fast.behind) return 0;
    PyObject *r = call_method(in, M_C_PULL, NULL, 0);
    if (r == NULL) {
        python_error(in, function);
        compiled_off(in);
        return -1;
    }
    Py_DECREF(r);
    in->fast.behind = 0;
    return 0;
}

/* After a Python call that may change variables: the variables into the buffers (the slave
 * may end the compiled path: False, or an exception, which is logged). */
static void compiled_push(Instance *in, const char *function) {
    if (!in->fast.active) return;
    PyObject *r = call_method(in, M_C_PUSH, NULL, 0);
    int go_on = r ? PyObject_IsTrue(r) : -1;
    Py_XDECREF(r);
    if (go_on < 0) {
        char *text = format_exception();
        logf_status(in, fmi2Warning, "%s: the compiled step path ended, fmi2DoStep takes the "
                    "Python path: %s", function, text ? text : "(no message)");
        free(text);
    }
    if (go_on != 1) compiled_off(in);
}

/* fmi2GetReal from the buffers: 1 if every vr is a buffered input or output (values read). */
static int compiled_get(const Instance *in, const fmi2ValueReference vr[], size_t nvr,
                        fmi2Real value[]) {
    const Compiled *f = &in->fast;
    if (!f->active) return 0;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] >= f->n_slot || f->slot[vr[i]] == -1) return 0;
    for (size_t i = 0; i < nvr; i++) {
        int32_t k = f->slot[vr[i]];
        value[i] = k >= 0 ? f->in[k] : f->out[-2 - k];
    }
    return 1;
}

/* fmi2SetReal into the buffer: 1 if every vr is a buffered input (values written). */
static int compiled_set(Instance *in, const fmi2ValueReference vr[], size_t nvr,
                        const fmi2Real value[]) {
    Compiled *f = &in->fast;
    if (!f->active) return 0;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] >= f->n_slot || f->slot[vr[i]] < 0) return 0;
    for (size_t i = 0; i < nvr; i++) f->in[f->slot[vr[i]]] = value[i];
    if (nvr) f->behind = 1;
    return 1;
}

/* The value-reference list for (kind, vr[]): cached, borrowed reference; NULL on error. */
static PyObject *vr_list(Instance *in, int kind, const fmi2ValueReference *vr, size_t n) {
    VrEntry *entries = in->cache[kind];
    for (int j = 0; j < VR_CACHE; j++) {
        VrEntry *e = &entries[j];
        if (e->list != NULL && e->n == n && PyList_GET_SIZE(e->list) == (Py_ssize_t)n &&
            (n == 0 || memcmp(e->vr, vr, n * sizeof *vr) == 0))
            return e->list;
    }
    PyObject *list = PyList_New((Py_ssize_t)n);
    if (list == NULL) return NULL;
    for (size_t i = 0; i < n; i++) {
        PyObject *v = PyLong_FromUnsignedLong(vr[i]);
        if (v == NULL) { Py_DECREF(list); return NULL; }
        PyList_SET_ITEM(list, (Py_ssize_t)i, v);
    }
    fmi2ValueReference *copy = malloc(n ? n * sizeof *vr : 1);
    if (copy == NULL) { Py_DECREF(list); PyErr_NoMemory(); return NULL; }
    if (n) memcpy(copy, vr, n * sizeof *vr);
    VrEntry *e = &entries[in->cache_next[kind]++ % VR_CACHE];
    Py_XDECREF(e->list);
    free(e->vr);
    e->list = list;
    e->vr = copy;
    e->n = n;
    return list;
}

/* The result of a getter as a sequence of n items: new reference to a list or tuple. */
static PyObject *as_values(PyObject *result, size_t n, const char *function) {
    PyObject *seq = PySequence_Fast(result, "the getter must return a sequence");
    if (seq == NULL) return NULL;
    if (PySequence_Fast_GET_SIZE(seq) != (Py_ssize_t)n) {
        PyErr_Format(PyExc_ValueError, "%s: the slave returned %zd values for %zu value references",
                     function, PySequence_Fast_GET_SIZE(seq), n);
        Py_DECREF(seq);
        return NULL;
    }
    return seq;
}

/* ------------------------------------------------------------------ call scaffolding */
static Instance *checked(fmi2Component c) {
    Instance *in = (Instance *)c;
    return (in != NULL && in->magic == INSTANCE_MAGIC) ? in : NULL;
}

/* 1 if `function` is allowed in the current state, else logs why (nothing changes). */
static int allowed(Instance *in, int op, const char *function) {
    if (ALLOWED[in->state] & OP(op)) return 1;
    logf_status(in, fmi2Error, "%s: not allowed in state %s (%s); nothing was changed", function,
                STATE_NAMES[in->cb.fmi3][in->state], in->cb.fmi3
                    ? "FMI 3.0 co-simulation state machine, standard section 4.3"
                    : "FMI 2.0 co-simulation state machine, standard section 4.2.4");
    return 0;
}

/* Python is gone (a host that finalized its interpreter, then freed us from an exit handler):
 * nothing Python may be touched any more. */
static int python_gone(void) { return !Py_IsInitialized(); }

#define ENTER(fn, op)                                                    \
    Instance *in = checked(c);                                             \
    if (in == NULL) return fmi2Error;                                      \
    if (!allowed(in, (op), (fn))) return fmi2Error;                      \
    if (python_gone()) return fmi2Error;                                   \
    PyGILState_STATE gil = PyGILState_Ensure();                            \
    if (compiled_pull(in, (fn)) != 0) { PyGILState_Release(gil); return fmi2Error; }

/* A getter or setter with nvr > 0 needs both arrays (FMI 2.0 allows NULL only for nvr == 0). */
#define CHECK_ARRAYS(fn, op, vr, values, nvr)                            \
    Instance *in = checked(c);                                             \
    if (in == NULL) return fmi2Error;                                      \
    if ((nvr) > 0 && ((vr) == NULL || (values) == NULL)) {                 \
        logf_status(in, fmi2Error, "%s: %s is NULL with nvr = %zu; refused, nothing was " \
                    "changed", (fn), (vr) == NULL ? "the value-reference array vr" :      \
                    "the value array", (size_t)(nvr));                     \
        return fmi2Error;                                                  \
    }                                                                      \
    if (!allowed(in, (op), (fn))) return fmi2Error
#define ENTER_PYTHON(fn)                                                   \
    if (python_gone()) return fmi2Error;                                   \
    PyGILState_STATE gil = PyGILState_Ensure();                            \
    if (compiled_pull(in, (fn)) != 0) { PyGILState_Release(gil); return fmi2Error; }
#define ENTER_ARRAYS(fn, op, vr, values, nvr)                            \
    CHECK_ARRAYS(fn, op, vr, values, nvr);                                 \
    ENTER_PYTHON(fn)

/* A NULL pointer argument the call needs: one log line, fmi2Error, nothing changed. */
static fmi2Status null_argument(Instance *in, const char *function, const char *what) {
    logf_status(in, fmi2Error, "%s: %s is NULL; refused, nothing was changed", function, what);
    return fmi2Error;
}

#define LEAVE(status) do { drain_log(in); PyGILState_Release(gil); return (status); } while (0)
/* LEAVE after a call that may have changed the slave's variables (the compiled path's buffers) */
#define LEAVE_PUSH(fn, status) do { compiled_push(in, (fn)); LEAVE(status); } while (0)
#define FAIL(fn) do { fmi2Status st_ = python_error(in, (fn)); compiled_push(in, (fn)); drain_log(in); \
                      PyGILState_Release(gil); return st_; } while (0)
#define FAIL_STATE(fn) do { fmi2Status st_ = python_error_state(in, (fn)); compiled_off(in); \
                            PyGILState_Release(gil); return st_; } while (0)

/* ------------------------------------------------------------------ FMI: lifecycle */
static Instance *new_instance(const char *instanceName, int visible, int loggingOn) {
    Instance *in = calloc(1, sizeof *in);
    if (in == NULL) return NULL;
    in->magic = INSTANCE_MAGIC;
    in->name = str_dup(instanceName ? instanceName : "");
    in->visible = visible;
    in->logging_on = loggingOn;
    in->state = ST_INSTANTIATED;
    in->time_vr = -1;
    in->fast.h_ok = NAN;
    return in;
}

static void free_c_instance(Instance *in) {
    compiled_off(in);
    in->magic = 0;
    free(in->name);
    free(in->resources);
    free(in->guid);
    free(in->enum_vr);
    free(in);
}

static fmi2Component instantiate_slave(Instance *in, const char *guid, const char *resourceLocation);

static fmi2Component b_instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                   fmi2String resourceLocation,
                                   const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                   fmi2Boolean loggingOn) {
    if (functions == NULL) return NULL;
    Instance *in = new_instance(instanceName, visible != fmi2False, loggingOn != fmi2False);
    if (in == NULL) return NULL;
    in->cb.logger = functions->logger;
    in->cb.env = functions->componentEnvironment;
    if (fmuType != fmi2CoSimulation) {
        log_status(in, fmi2Error, NULL, "fmi2Instantiate: this FMU supports co-simulation only");
        free_c_instance(in);
        return NULL;
    }
    if (resourceLocation == NULL || (in->resources = uri_to_path(resourceLocation)) == NULL) {
        log_status(in, fmi2Error, NULL, "fmi2Instantiate: no fmuResourceLocation given");
        free_c_instance(in);
        return NULL;
    }
    return instantiate_slave(in, guid, resourceLocation);
}

/* FMI 3.0: resourcePath is a file-system path ending in a separator (no URI). */
static fmi2Component b_instantiate3(fmi3String instanceName, fmi3String instantiationToken,
                                    fmi3String resourcePath, fmi3Boolean visible,
                                    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                    fmi3Boolean earlyReturnAllowed,
                                    const fmi3ValueReference requiredIntermediateVariables[],
                                    size_t nRequiredIntermediateVariables,
                                    fmi3InstanceEnvironment instanceEnvironment,
                                    fmi3LogMessageCallback logMessage,
                                    fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    Instance *in = new_instance(instanceName, visible, loggingOn);
    if (in == NULL) return NULL;
    in->cb.fmi3 = 1;
    in->cb.log3 = logMessage;
    in->cb.env = instanceEnvironment;
    if (eventModeUsed) {
        log_status(in, fmi2Error, NULL, "fmi2Instantiate: eventModeUsed is true, but this FMU has "
                   "no Event Mode (hasEventMode=\"false\" in its modelDescription.xml)");
        free_c_instance(in);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0)
        log_status(in, fmi2Warning, NULL, "fmi2Instantiate: requiredIntermediateVariables are "
                   "ignored: this FMU provides no intermediate update (providesIntermediateUpdate="
                   "\"false\"); values are available at communication points only");
    size_t n = resourcePath ? strlen(resourcePath) : 0;
    if (n == 0 || (in->resources = malloc(n + 1)) == NULL) {
        log_status(in, fmi2Error, NULL, "fmi2Instantiate: no resourcePath given");
        free_c_instance(in);
        return NULL;
    }
    memcpy(in->resources, resourcePath, n + 1);
    while (n > 1 && in->resources[n - 1] == '/') in->resources[--n] = '\0';
    return instantiate_slave(in, instantiationToken, resourcePath);
}

/* The part of fmi2Instantiate / fmi3InstantiateCoSimulation after the callbacks and the
 * resources folder are known: GUID check, interpreter, slave. */
static fmi2Component instantiate_slave(Instance *in, const char *guid, const char *resourceLocation) {
    char why[2048], module_name[512];
    /* the GUID the host read from the modelDescription.xml it holds must be this FMU's */
    in->guid = own_guid(in->resources);
    if (guid == NULL || (in->guid != NULL && strcmp(guid, in->guid) != 0)) {
        logf_status(in, fmi2Error, "fmi2Instantiate: fmuGUID %s is not the GUID %s of this FMU "
                    "(" MAGLEV_MODEL_IDENTIFIER ", modelDescription.xml next to %s): the host's model "
                    "description belongs to another FMU or another build; refused",
                    guid ? guid : "(NULL)", in->guid ? in->guid : "?", in->resources);
        goto fail_c;
    }
    if (in->guid == NULL) {
        logf_status(in, fmi2Warning, "fmi2Instantiate: neither %s/guid.txt nor ../modelDescription.xml "
                    "can be read; fmuGUID %s is taken as the FMU's GUID without a check",
                    in->resources, guid);
        in->guid = str_dup(guid);
    }
    if (!read_module_name(in->resources, module_name, sizeof module_name)) {
        logf_status(in, fmi2Error, "fmi2Instantiate: %s/slavemodule.txt is missing or empty "
                    "(fmuResourceLocation %s)", in->resources, resourceLocation);
        goto fail_c;
    }
    if (ensure_interpreter(why, sizeof why) != 0) {
        logf_status(in, fmi2Error, "fmi2Instantiate: %s. Set PYTHONHOME to the prefix of the "
                    "Python " PY_MAJOR_MINOR " runtime whose standard library should be used", why);
        goto fail_c;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    if (s_msg == NULL) {
        s_msg = PyUnicode_InternFromString("msg");
        s_category = PyUnicode_InternFromString("category");
        s_status = PyUnicode_InternFromString("status");
    }
    /* resources/ on sys.path (first, as PythonFMU does), then the slave module and class */
    PyObject *sys_path = PySys_GetObject("path");          /* borrowed */
    PyObject *folder = PyUnicode_DecodeFSDefault(in->resources);
    if (sys_path == NULL || folder == NULL || !PyList_Check(sys_path)) {
        Py_XDECREF(folder);
        python_error(in, "fmi2Instantiate (sys.path)");
        goto fail_py;
    }
    int present = PySequence_Contains(sys_path, folder);
    if (present == 0) present = PyList_Insert(sys_path, 0, folder) == 0 ? 1 : -1;
    Py_DECREF(folder);
    if (present < 0) {
        python_error(in, "fmi2Instantiate (sys.path)");
        goto fail_py;
    }
    PyObject *module = PyImport_ImportModule(module_name);
    if (module == NULL) {
        /* name the missing package of a ModuleNotFoundError in the advice */
        char missing[256] = "<package>";
        PyObject *et, *ev, *etb;
        PyErr_Fetch(&et, &ev, &etb);
        PyErr_NormalizeException(&et, &ev, &etb);
        if (ev != NULL && PyErr_GivenExceptionMatches(ev, PyExc_ModuleNotFoundError)) {
            PyObject *name = PyObject_GetAttrString(ev, "name");
            const char *utf8 = (name && PyUnicode_Check(name)) ? PyUnicode_AsUTF8(name) : NULL;
            if (utf8) {
                const char *dot = strchr(utf8, '.');
                snprintf(missing, sizeof missing, "%.*s", dot ? (int)(dot - utf8) : (int)strlen(utf8), utf8);
            }
            Py_XDECREF(name);
            PyErr_Clear();
        }
        PyErr_Restore(et, ev, etb);
        char *text = format_exception();
        const char *exe = NULL;
        PyObject *prefix = PySys_GetObject("prefix");
        if (prefix && PyUnicode_Check(prefix)) exe = PyUnicode_AsUTF8(prefix);
        PyErr_Clear();
        size_t n = strlen(text) + 2048;
        char *message = malloc(n);
        if (message) {
            snprintf(message, n, "fmi2Instantiate: the FMU's Python code cannot be imported "
                     "(module '%s' from %s): %s"
                     "What to do: install what is missing into the Python " PY_MAJOR_MINOR
                     " environment that runs this FMU (prefix %s), e.g. with "
                     "'python" PY_MAJOR_MINOR " -m pip install %s', or run the host with "
                     "the Python environment the FMU was built for.",
                     module_name, in->resources, text, exe ? exe : "unknown", missing);
            log_status(in, fmi2Error, "logStatusError", message);
        }
        free(message);
        free(text);
        goto fail_py;
    }
    in->cls = find_slave_class(module);
    Py_DECREF(module);
    if (in->cls == NULL) {
        if (PyErr_Occurred()) PyErr_Clear();
        logf_status(in, fmi2Error, "fmi2Instantiate: module '%s' defines no slave class "
                    "(FMU_SLAVE_CLASS, a class named " MAGLEV_MODEL_IDENTIFIER ", or a "
                    "subclass of pythonfmu.Fmi2Slave)", module_name);
        goto fail_py;
    }
    if (create_python_instance(in) != 0) {
        python_error(in, "fmi2Instantiate (creating the slave)");
        goto fail_py;
    }
    PyGILState_Release(gil);
    return in;

fail_py:
    clear_python_instance(in);
    Py_CLEAR(in->cls);
    PyGILState_Release(gil);
fail_c:
    free_c_instance(in);
    return NULL;
}

static void b_free_instance(fmi2Component c) {
    Instance *in = checked(c);
    if (in == NULL) return;
    if (!python_gone()) {
        PyGILState_STATE gil = PyGILState_Ensure();
        drain_log(in);
        clear_python_instance(in);
        Py_CLEAR(in->cls);
        PyGILState_Release(gil);
    }
    for (size_t i = 0; i < in->n_categories; i++) free(in->categories[i]);
    free(in->categories);
    free_c_instance(in);
}

static fmi2Status b_set_debug_logging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                                      const fmi2String categories[]) {
    Instance *in = checked(c);
    if (in == NULL) return fmi2Error;
    for (size_t i = 0; i < in->n_categories; i++) free(in->categories[i]);
    free(in->categories);
    in->categories = NULL;
    in->n_categories = 0;
    in->logging_on = loggingOn != fmi2False;
    if (n > 0 && categories != NULL) {
        in->categories = calloc(n, sizeof *in->categories);
        if (in->categories == NULL) return fmi2Error;
        for (size_t i = 0; i < n; i++)
            if (categories[i] != NULL) in->categories[in->n_categories++] = strdup(categories[i]);
    }
    return fmi2OK;
}

static fmi2Status b_setup_experiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                     fmi2Real tolerance, fmi2Real startTime,
                                     fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *in0 = checked(c);
    if (in0 != NULL && (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) &&
                        stopTime >= startTime)) || (toleranceDefined && !(isfinite(tolerance) &&
                        tolerance > 0.0)))) {
        logf_status(in0, fmi2Error, "fmi2SetupExperiment: startTime %.17g, stopTime %.17g "
                    "(defined: %d), tolerance %.17g (defined: %d): the start time must be finite, "
                    "a defined stop time finite and >= the start time, a defined tolerance finite "
                    "and > 0; refused, nothing was changed", startTime, stopTime,
                    stopTimeDefined != fmi2False, tolerance, toleranceDefined != fmi2False);
        return fmi2Error;
    }
    ENTER("fmi2SetupExperiment", OP_SETUP);
    PyObject *args[3] = {PyFloat_FromDouble(startTime),
                         stopTimeDefined ? PyFloat_FromDouble(stopTime) : Py_NewRef(Py_None),
                         toleranceDefined ? PyFloat_FromDouble(tolerance) : Py_NewRef(Py_None)};
    PyObject *r = (args[0] && args[1] && args[2]) ? call_method(in, M_SETUP, args, 3) : NULL;
    for (int i = 0; i < 3; i++) Py_XDECREF(args[i]);
    if (r == NULL) FAIL_STATE("fmi2SetupExperiment");
    Py_DECREF(r);
    in->start_time = startTime;
    LEAVE(fmi2OK);
}

static fmi2Status simple_call(Instance *in, int m, const char *function) {
    PyObject *r = call_method(in, m, NULL, 0);
    if (r == NULL) return python_error_state(in, function);
    Py_DECREF(r);
    return fmi2OK;
}

static fmi2Status b_enter_initialization_mode(fmi2Component c) {
    ENTER("fmi2EnterInitializationMode", OP_ENTER_INIT);
    fmi2Status st = simple_call(in, M_ENTER, "fmi2EnterInitializationMode");
    if (st == fmi2OK) in->state = STATE_AFTER[OP_ENTER_INIT];
    LEAVE(st);
}

static fmi2Status b_exit_initialization_mode(fmi2Component c) {
    ENTER("fmi2ExitInitializationMode", OP_EXIT_INIT);
    fmi2Status st = simple_call(in, M_EXIT, "fmi2ExitInitializationMode");
    if (st == fmi2OK) {
        in->state = STATE_AFTER[OP_EXIT_INIT];
        in->check_point = 1;        /* the first step starts at the experiment's start time */
        in->next_point = in->start_time;
        in->first_step = 1;
        in->last_successful = in->start_time;
        in->wants_terminate = 0;
        compiled_on(in);
    }
    LEAVE(st);
}

static fmi2Status b_terminate(fmi2Component c) {
    ENTER("fmi2Terminate", OP_TERMINATE);
    fmi2Status st = simple_call(in, M_TERMINATE, "fmi2Terminate");
    if (st == fmi2OK) in->state = STATE_AFTER[OP_TERMINATE];
    LEAVE_PUSH("fmi2Terminate", st);
}

static fmi2Status b_reset(fmi2Component c) {
    ENTER("fmi2Reset", OP_RESET);
    drain_log(in);
    clear_python_instance(in);          /* a new Python instance, as PythonFMU does */
    if (create_python_instance(in) != 0) FAIL_STATE("fmi2Reset");
    in->state = STATE_AFTER[OP_RESET];
    in->check_point = 0;
    in->start_time = 0.0;
    in->wants_terminate = 0;
    in->last_successful = 0.0;
    LEAVE(fmi2OK);
}

/* ------------------------------------------------------------------ FMI: getters */
static fmi2Status b_get_real(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                             fmi2Real value[]) {
    CHECK_ARRAYS("fmi2GetReal", OP_GET, vr, value, nvr);
    if (compiled_get(in, vr, nvr, value)) return fmi2OK;
    ENTER_PYTHON("fmi2GetReal");
    PyObject *args[2] = {NULL, vr_list(in, K_GET_R, vr, nvr)};
    PyObject *r = args[1] ? call_method(in, M_GET_R, args + 1, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET) : NULL;
    PyObject *seq = r ? as_values(r, nvr, "fmi2GetReal") : NULL;
    Py_XDECREF(r);
    if (seq == NULL) FAIL("fmi2GetReal");
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (size_t i = 0; i < nvr; i++) {
        PyObject *v = items[i];
        value[i] = PyFloat_CheckExact(v) ? PyFloat_AS_DOUBLE(v) : PyFloat_AsDouble(v);
    }
    Py_DECREF(seq);
    if (PyErr_Occurred()) FAIL("fmi2GetReal");
    LEAVE(fmi2OK);
}

static fmi2Status b_get_integer(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                fmi2Integer value[]) {
    ENTER_ARRAYS("fmi2GetInteger", OP_GET, vr, value, nvr);
    PyObject *args[2] = {NULL, vr_list(in, K_GET_I, vr, nvr)};
    PyObject *r = args[1] ? call_method(in, M_GET_I, args + 1, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET) : NULL;
    PyObject *seq = r ? as_values(r, nvr, "fmi2GetInteger") : NULL;
    Py_XDECREF(r);
    if (seq == NULL) FAIL("fmi2GetInteger");
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (size_t i = 0; i < nvr && !PyErr_Occurred(); i++) {
        long v = PyLong_AsLong(items[i]);
        if (!PyErr_Occurred() && (v < INT_MIN || v > INT_MAX))
            PyErr_Format(PyExc_OverflowError, "integer %ld does not fit fmi2Integer", v);
        value[i] = (fmi2Integer)v;
    }
    Py_DECREF(seq);
    if (PyErr_Occurred()) FAIL("fmi2GetInteger");
    LEAVE(fmi2OK);
}

static fmi2Status b_get_boolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                fmi2Boolean value[]) {
    ENTER_ARRAYS("fmi2GetBoolean", OP_GET, vr, value, nvr);
    PyObject *args[2] = {NULL, vr_list(in, K_GET_B, vr, nvr)};
    PyObject *r = args[1] ? call_method(in, M_GET_B, args + 1, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET) : NULL;
    PyObject *seq = r ? as_values(r, nvr, "fmi2GetBoolean") : NULL;
    Py_XDECREF(r);
    if (seq == NULL) FAIL("fmi2GetBoolean");
    PyObject **items = PySequence_Fast_ITEMS(seq);
    int bad = 0;
    for (size_t i = 0; i < nvr && !bad; i++) {
        int t = PyObject_IsTrue(items[i]);
        bad = t < 0;
        value[i] = t > 0 ? fmi2True : fmi2False;
    }
    Py_DECREF(seq);
    if (bad) FAIL("fmi2GetBoolean");
    LEAVE(fmi2OK);
}

static fmi2Status b_get_string(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                               fmi2String value[]) {
    ENTER_ARRAYS("fmi2GetString", OP_GET, vr, value, nvr);
    PyObject *args[2] = {NULL, vr_list(in, K_GET_S, vr, nvr)};
    PyObject *r = args[1] ? call_method(in, M_GET_S, args + 1, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET) : NULL;
    PyObject *seq = r ? as_values(r, nvr, "fmi2GetString") : NULL;
    Py_XDECREF(r);
    PyObject *kept = seq ? PySequence_Tuple(seq) : NULL;   /* immutable: the char* stay valid */
    Py_XDECREF(seq);
    if (kept == NULL) FAIL("fmi2GetString");
    for (size_t i = 0; i < nvr; i++) {
        PyObject *s = PyTuple_GET_ITEM(kept, (Py_ssize_t)i);
        const char *text = PyUnicode_Check(s) ? PyUnicode_AsUTF8(s) : NULL;
        if (text == NULL) {
            if (!PyErr_Occurred())
                PyErr_Format(PyExc_TypeError, "get_string returned a %s, not a str",
                             Py_TYPE(s)->tp_name);
            Py_DECREF(kept);
            FAIL("fmi2GetString");
        }
        value[i] = text;
    }
    Py_XSETREF(in->strings, kept);      /* valid until the next fmi2GetString */
    LEAVE(fmi2OK);
}

/* ------------------------------------------------------------------ FMI: setters */
typedef PyObject *(*ToPy)(const void *values, size_t i);
static PyObject *real_to_py(const void *v, size_t i) { return PyFloat_FromDouble(((const fmi2Real *)v)[i]); }
static PyObject *int_to_py(const void *v, size_t i) { return PyLong_FromLong(((const fmi2Integer *)v)[i]); }
static PyObject *bool_to_py(const void *v, size_t i) { return PyBool_FromLong(((const fmi2Boolean *)v)[i]); }
static PyObject *str_to_py(const void *v, size_t i) {
    const char *s = ((const fmi2String *)v)[i];
    return PyUnicode_FromString(s ? s : "");
}

static fmi2Status set_values(Instance *in, int kind, int m, const fmi2ValueReference vr[],
                             size_t nvr, const void *values, ToPy convert, const char *function) {
    PyObject *vrs = vr_list(in, kind, vr, nvr);
    PyObject *list = vrs ? PyList_New((Py_ssize_t)nvr) : NULL;
    if (list == NULL) return python_error(in, function);
    for (size_t i = 0; i < nvr; i++) {
        PyObject *v = convert(values, i);
        if (v == NULL) {
            Py_DECREF(list);
            return python_error(in, function);
        }
        PyList_SET_ITEM(list, (Py_ssize_t)i, v);
    }
    PyObject *args[3] = {NULL, vrs, list};
    PyObject *r = call_method(in, m, args + 1, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET);
    Py_DECREF(list);
    if (r == NULL) return python_error(in, function);
    Py_DECREF(r);
    return fmi2OK;
}

#define SETTER(fname, ctype, kind, method, convert, label)                                  \
    static fmi2Status fname(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,      \
                            const ctype value[]) {                                          \
        ENTER_ARRAYS(label, OP_SET, vr, value, nvr);                                       \
        fmi2Status st = set_values(in, kind, method, vr, nvr, value, convert, label);       \
        LEAVE_PUSH(label, st);                                                              \
    }
static fmi2Status b_set_real(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                             const fmi2Real value[]) {
    CHECK_ARRAYS("fmi2SetReal", OP_SET, vr, value, nvr);
    if (compiled_set(in, vr, nvr, value)) return fmi2OK;
    ENTER_PYTHON("fmi2SetReal");
    fmi2Status st = set_values(in, K_SET_R, M_SET_R, vr, nvr, value, real_to_py, "fmi2SetReal");
    LEAVE_PUSH("fmi2SetReal", st);
}
SETTER(b_set_integer, fmi2Integer, K_SET_I, M_SET_I, int_to_py, "fmi2SetInteger")
SETTER(b_set_boolean, fmi2Boolean, K_SET_B, M_SET_B, bool_to_py, "fmi2SetBoolean")
SETTER(b_set_string, fmi2String, K_SET_S, M_SET_S, str_to_py, "fmi2SetString")

/* ------------------------------------------------------------------ FMI: stepping */
static fmi2Status b_do_step(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Instance *in = checked(c);
    if (in == NULL) return fmi2Error;
    if (!allowed(in, OP_DO_STEP, "fmi2DoStep")) return fmi2Error;
    if (!(isfinite(t) && isfinite(h) && h > 0.0 && isfinite(t + h))) {
        logf_status(in, fmi2Error, "fmi2DoStep: currentCommunicationPoint %.17g, "
                    "communicationStepSize %.17g: both must be finite, the step > 0 (and their "
                    "sum finite); refused, nothing was changed", t, h);
        return fmi2Error;
    }
    if (in->check_point) {
        double tol = 1e-9 * fmax(1.0, fabs(t));
        if (!(fabs(t - in->next_point) <= tol)) {
            logf_status(in, fmi2Error, "fmi2DoStep: currentCommunicationPoint %.17g is not %s, "
                        "%.17g; refused, nothing was changed (restore an FMU state with "
                        "fmi2SetFMUstate to step from another point)", t,
                        in->first_step ? "the start time of the experiment (fmi2SetupExperiment, 0 without it)"
                            : "the end of the previous step", in->next_point);
            return fmi2Error;
        }
    }
    int64_t code = C_DEFER;
    if (in->fast.active && h == in->fast.h_ok) {
        code = in->fast.entry(t, h, in->fast.table, in->fast.sizes);   /* no interpreter */
        if (code != C_DEFER) in->fast.behind = 1;
        if (code == C_DONE) {
            in->next_point = t + h;
            in->check_point = 1;
            in->first_step = 0;
            in->last_successful = t + h;
            in->wants_terminate = 0;
            return fmi2OK;
        }
    }
    if (python_gone()) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    if (compiled_pull(in, "fmi2DoStep") != 0) { PyGILState_Release(gil); return fmi2Error; }
    /* the Python step, or (an event or a failure of the compiled step) the slave's report */
    int event = code != C_DEFER;
    PyObject *args[4] = {NULL, PyFloat_FromDouble(t), PyFloat_FromDouble(h),
                         event ? PyLong_FromLongLong(code) : NULL};
    PyObject *r = (args[1] && args[2] && (!event || args[3]))
                      ? call_method(in, event ? M_C_EVENT : M_STEP, args + 1,
                                    (event ? 3 : 2) | PY_VECTORCALL_ARGUMENTS_OFFSET)
                      : NULL;
    Py_XDECREF(args[1]);
    Py_XDECREF(args[2]);
    Py_XDECREF(args[3]);
    int ok = r ? PyObject_IsTrue(r) : -1;
    Py_XDECREF(r);
    if (ok < 0) FAIL_STATE("fmi2DoStep");
    if (ok && !event) in->fast.h_ok = h;   /* the Python step accepted this step size */
    compiled_push(in, "fmi2DoStep");
    if (ok) {
        in->next_point = t + h;
        in->check_point = 1;
        in->first_step = 0;
        in->last_successful = t + h;
        in->wants_terminate = 0;
        LEAVE(fmi2OK);
    }
    /* do_step said no (fmi2Discard): the standard's StepFailed state (FMI 2.0, section
     * 4.2.4).  The slave kept its state at t (maglev_fmi refuses a step without changing
     * anything), but a master may only read variables and statuses there, terminate, reset,
     * or restore an FMU state (fmi2SetFMUstate, which sets the state it was saved in);
     * fmi2GetBooleanStatus(fmi2Terminated) reports true (FMPy then ends the run). */
    in->next_point = t;
    in->check_point = 1;
    in->wants_terminate = 1;
    in->last_successful = t;
    in->state = ST_STEP_FAILED;
    LEAVE(fmi2Discard);
}

static fmi2Status b_get_status(fmi2Component c, fmi2StatusKind s, fmi2Status *value) {
    Instance *in = checked(c);
    (void)s, (void)value;
    if (in == NULL) return fmi2Error;
    log_status(in, fmi2Discard, NULL, "fmi2GetStatus: no status is available (no asynchronous steps)");
    return fmi2Discard;
}

static fmi2Status b_get_real_status(fmi2Component c, fmi2StatusKind s, fmi2Real *value) {
    Instance *in = checked(c);
    if (in == NULL || value == NULL) return fmi2Error;
    if (!allowed(in, OP_STATUS, "fmi2GetRealStatus")) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) {
        log_status(in, fmi2Discard, NULL, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
        return fmi2Discard;
    }
    *value = in->last_successful;
    return fmi2OK;
}

static fmi2Status b_get_integer_status(fmi2Component c, fmi2StatusKind s, fmi2Integer *value) {
    Instance *in = checked(c);
    (void)s, (void)value;
    if (in == NULL) return fmi2Error;
    log_status(in, fmi2Discard, NULL, "fmi2GetIntegerStatus: no integer status is available");
    return fmi2Discard;
}

static fmi2Status b_get_boolean_status(fmi2Component c, fmi2StatusKind s, fmi2Boolean *value) {
    Instance *in = checked(c);
    if (in == NULL || value == NULL) return fmi2Error;
    if (!allowed(in, OP_STATUS, "fmi2GetBooleanStatus")) return fmi2Error;
    if (s != fmi2Terminated) {
        log_status(in, fmi2Discard, NULL, "fmi2GetBooleanStatus: only fmi2Terminated is available");
        return fmi2Discard;
    }
    *value = in->wants_terminate ? fmi2True : fmi2False;
    return fmi2OK;
}

static fmi2Status b_get_string_status(fmi2Component c, fmi2StatusKind s, fmi2String *value) {
    Instance *in = checked(c);
    (void)s, (void)value;
    if (in == NULL) return fmi2Error;
    log_status(in, fmi2Discard, NULL, "fmi2GetStringStatus: no string status is available");
    return fmi2Discard;
}

static fmi2Status b_unsupported(fmi2Component c, const char *function) {
    Instance *in = checked(c);
    if (in == NULL) return fmi2Error;
    logf_status(in, fmi2Error, "%s: not supported by this FMU (see its modelDescription.xml)",
                function);
    return fmi2Error;
}

/* ------------------------------------------------------------------ FMI: FMU state */
/* Our FMU state object (any FMU of this wrapper), or NULL.  FMU states carry the identity of
 * their FMU (model identifier and GUID): another FMU's state is refused by same_fmu. */
static FmuState *checked_state(fmi2FMUstate s) {
    FmuState *st = (FmuState *)s;
    return (st != NULL && st->magic == STATE_MAGIC) ? st : NULL;
}

static void set_identity(char model[ID_SIZE], char guid[ID_SIZE], const Instance *in) {
    memset(model, 0, ID_SIZE);
    memset(guid, 0, ID_SIZE);
    snprintf(model, ID_SIZE, "%s", MAGLEV_MODEL_IDENTIFIER);
    snprintf(guid, ID_SIZE, "%s", in->guid ? in->guid : "");
}

/* 1 if the identity fields name this FMU; else logs which FMU they name (nothing changes). */
static int same_fmu(Instance *in, const char *model, const char *guid, const char *function) {
    char mine_m[ID_SIZE], mine_g[ID_SIZE];
    set_identity(mine_m, mine_g, in);
    if (memchr(model, '\0', ID_SIZE) && memchr(guid, '\0', ID_SIZE) &&
        strcmp(model, mine_m) == 0 && strcmp(guid, mine_g) == 0)
        return 1;
    logf_status(in, fmi2Error, "%s: the FMU state belongs to the FMU %.*s %.*s, not to this FMU "
                "%s %s; refused, nothing was changed", function, ID_SIZE - 1, model, ID_SIZE - 1,
                guid, mine_m, mine_g);
    return 0;
}

/* The slave's _check_fmu_state(state), if it has one: raises (a refusal) for a state it cannot
 * restore.  0 if the state may be restored, -1 with a Python exception set. */
static int slave_checks_state(Instance *in, PyObject *py) {
    if (in->obj == NULL || !PyObject_HasAttrString(in->obj, "_check_fmu_state")) return 0;
    PyObject *r = PyObject_CallMethod(in->obj, "_check_fmu_state", "(O)", py);
    if (r == NULL) return -1;
    Py_DECREF(r);
    return 0;
}

static fmi2Status b_get_fmu_state(fmi2Component c, fmi2FMUstate *state) {
    ENTER("fmi2GetFMUstate", OP_FMU_STATE);
    if (state == NULL) {
        null_argument(in, "fmi2GetFMUstate", "FMUstate (the pointer to the state)");
        PyGILState_Release(gil);
        return fmi2Error;
    }
    FmuState *st = checked_state(*state);      /* a state to overwrite, or a new one */
    if (st != NULL && !same_fmu(in, st->model, st->guid, "fmi2GetFMUstate")) LEAVE(fmi2Error);
    PyObject *py = call_method(in, M_GET_STATE, NULL, 0);
    if (py == NULL) FAIL("fmi2GetFMUstate");
    if (st == NULL) {
        st = calloc(1, sizeof *st);
        if (st == NULL) { Py_DECREF(py); LEAVE(fmi2Error); }
        st->magic = STATE_MAGIC;
    }
    Py_XSETREF(st->py, py);
    set_identity(st->model, st->guid, in);
    st->machine = in->state;
    st->check_point = in->check_point;
    st->next_point = in->next_point;
    *state = st;
    LEAVE(fmi2OK);
}

static fmi2Status b_set_fmu_state(fmi2Component c, fmi2FMUstate state) {
    ENTER("fmi2SetFMUstate", OP_FMU_STATE);
    FmuState *st = checked_state(state);
    if (st == NULL) {
        log_status(in, fmi2Error, NULL, state == NULL ? "fmi2SetFMUstate: FMUstate is NULL; refused"
                   : "fmi2SetFMUstate: not an FMU state of this FMU; refused");
        LEAVE(fmi2Error);
    }
    if (!same_fmu(in, st->model, st->guid, "fmi2SetFMUstate")) LEAVE(fmi2Error);
    if (slave_checks_state(in, st->py) != 0) FAIL("fmi2SetFMUstate");   /* refused: unchanged */
    PyObject *args[2] = {NULL, st->py};
    PyObject *r = call_method(in, M_SET_STATE, args + 1, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET);
    if (r == NULL) FAIL_STATE("fmi2SetFMUstate");
    Py_DECREF(r);
    in->state = st->machine;
    in->check_point = st->check_point;
    in->next_point = st->next_point;
    in->first_step = 0;
    in->wants_terminate = st->machine == ST_STEP_FAILED;
    in->fast.h_ok = NAN;                /* the restored slave checks the next step size again */
    LEAVE_PUSH("fmi2SetFMUstate", fmi2OK);
}

static fmi2Status b_free_fmu_state(fmi2Component c, fmi2FMUstate *state) {
    Instance *in = checked(c);
    if (in == NULL) return fmi2Error;
    if (state == NULL) return null_argument(in, "fmi2FreeFMUstate", "FMUstate (the pointer to the state)");
    FmuState *st = checked_state(*state);
    if (st == NULL) return *state == NULL ? fmi2OK : fmi2Error;
    if (!same_fmu(in, st->model, st->guid, "fmi2FreeFMUstate")) return fmi2Error;
    if (!python_gone()) {
        PyGILState_STATE gil = PyGILState_Ensure();
        Py_CLEAR(st->py);
        PyGILState_Release(gil);
    }
    st->magic = 0;
    free(st);
    *state = NULL;
    return fmi2OK;
}

/* The slave's part of a serialized state: _fmu_state_to_bytes(state) (GIL held). */
static PyObject *state_bytes(Instance *in, FmuState *st, const char *function) {
    PyObject *b = in->cls ? PyObject_CallMethod(in->cls, "_fmu_state_to_bytes", "(O)", st->py) : NULL;
    if (b != NULL && !PyBytes_Check(b)) {
        PyErr_Format(PyExc_TypeError, "%s: _fmu_state_to_bytes must return bytes", function);
        Py_CLEAR(b);
    }
    if (b == NULL && !PyErr_Occurred())
        PyErr_Format(PyExc_RuntimeError, "%s: the slave class is not available", function);
    return b;
}

/* A state argument that must be one of this FMU's states (logs why not). */
static FmuState *own_state(Instance *in, fmi2FMUstate state, const char *function) {
    FmuState *st = checked_state(state);
    if (st == NULL) {
        logf_status(in, fmi2Error, "%s: %s; refused", function,
                    state == NULL ? "FMUstate is NULL" : "not an FMU state of this FMU");
        return NULL;
    }
    return same_fmu(in, st->model, st->guid, function) ? st : NULL;
}

static fmi2Status b_serialized_fmu_state_size(fmi2Component c, fmi2FMUstate state, size_t *size) {
    ENTER("fmi2SerializedFMUstateSize", OP_FMU_STATE);
    FmuState *st = own_state(in, state, "fmi2SerializedFMUstateSize");
    if (st == NULL) LEAVE(fmi2Error);
    if (size == NULL) {
        null_argument(in, "fmi2SerializedFMUstateSize", "size");
        LEAVE(fmi2Error);
    }
    PyObject *b = state_bytes(in, st, "fmi2SerializedFMUstateSize");
    if (b == NULL) FAIL("fmi2SerializedFMUstateSize");
    *size = SER_HEADER + (size_t)PyBytes_GET_SIZE(b);
    Py_DECREF(b);
    LEAVE(fmi2OK);
}

static fmi2Status b_serialize_fmu_state(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                        size_t size) {
    ENTER("fmi2SerializeFMUstate", OP_FMU_STATE);
    FmuState *st = own_state(in, state, "fmi2SerializeFMUstate");
    if (st == NULL) LEAVE(fmi2Error);
    if (bytes == NULL) {
        null_argument(in, "fmi2SerializeFMUstate", "the byte array");
        LEAVE(fmi2Error);
    }
    PyObject *b = state_bytes(in, st, "fmi2SerializeFMUstate");
    if (b == NULL) FAIL("fmi2SerializeFMUstate");
    size_t n = (size_t)PyBytes_GET_SIZE(b);
    if (size < SER_HEADER + n) {
        Py_DECREF(b);
        logf_status(in, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed "
                    "(fmi2SerializedFMUstateSize)", size, SER_HEADER + n);
        LEAVE(fmi2Error);
    }
    uint32_t header = SER_HEADER;
    int32_t machine = st->machine, check_point = st->check_point;
    double next_point = st->next_point;
    memcpy(bytes, SER_MAGIC, 4);
    memcpy(bytes + 4, &header, 4);
    memcpy(bytes + 8, &machine, 4);
    memcpy(bytes + 12, &check_point, 4);
    memcpy(bytes + 16, &next_point, 8);
    memcpy(bytes + 24, st->model, ID_SIZE);
    memcpy(bytes + 24 + ID_SIZE, st->guid, ID_SIZE);
    memcpy(bytes + SER_HEADER, PyBytes_AS_STRING(b), n);
    Py_DECREF(b);
    LEAVE(fmi2OK);
}

/* The header of serialized bytes, checked: 1 if they are a state of this FMU, else logs why. */
static int read_header(Instance *in, const fmi2Byte bytes[], size_t size, int32_t *machine,
                       int32_t *check_point, double *next_point) {
    const char *f = "fmi2DeSerializeFMUstate";
    uint32_t header = 0;
    if (size < SER_HEADER || memcmp(bytes, SER_MAGIC, 4) != 0) {
        logf_status(in, fmi2Error, "%s: %zu bytes that are not an FMU state of this wrapper "
                    "(header '" SER_MAGIC "' of %u bytes expected); refused, nothing was changed",
                    f, size, SER_HEADER);
        return 0;
    }
    memcpy(&header, bytes + 4, 4);
    memcpy(machine, bytes + 8, 4);
    memcpy(check_point, bytes + 12, 4);
    memcpy(next_point, bytes + 16, 8);
    if (header != SER_HEADER || *machine < 0 || *machine >= N_STATES ||
        (*check_point != 0 && *check_point != 1) || (*check_point && !isfinite(*next_point))) {
        logf_status(in, fmi2Error, "%s: malformed header (size %u, state %d, check %d, "
                    "communication point %.17g); refused, nothing was changed", f,
                    (unsigned)header, (int)*machine, (int)*check_point, *next_point);
        return 0;
    }
    return same_fmu(in, bytes + 24, bytes + 24 + ID_SIZE, f);
}

static fmi2Status b_deserialize_fmu_state(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state) {
    ENTER("fmi2DeSerializeFMUstate", OP_FMU_STATE);
    int32_t machine, check_point;
    double next_point;
    if (bytes == NULL || state == NULL) {
        null_argument(in, "fmi2DeSerializeFMUstate", bytes == NULL ? "the byte array" : "FMUstate");
        LEAVE(fmi2Error);
    }
    FmuState *st = checked_state(*state);       /* a state to overwrite, or a new one */
    if (st != NULL && !same_fmu(in, st->model, st->guid, "fmi2DeSerializeFMUstate")) LEAVE(fmi2Error);
    if (!read_header(in, bytes, size, &machine, &check_point, &next_point)) LEAVE(fmi2Error);
    PyObject *raw = PyBytes_FromStringAndSize(bytes + SER_HEADER, (Py_ssize_t)(size - SER_HEADER));
    PyObject *py = raw && in->cls ? PyObject_CallMethod(in->cls, "_fmu_state_from_bytes", "(O)", raw) : NULL;
    Py_XDECREF(raw);
    if (py == NULL) FAIL("fmi2DeSerializeFMUstate");
    if (slave_checks_state(in, py) != 0) {      /* the slave refuses what it cannot restore */
        Py_DECREF(py);
        FAIL("fmi2DeSerializeFMUstate");
    }
    if (st == NULL) {
        st = calloc(1, sizeof *st);
        if (st == NULL) { Py_DECREF(py); LEAVE(fmi2Error); }
        st->magic = STATE_MAGIC;
    }
    Py_XSETREF(st->py, py);
    set_identity(st->model, st->guid, in);
    st->machine = machine;
    st->check_point = check_point;              /* the communication point of the bytes */
    st->next_point = next_point;
    *state = st;
    LEAVE(fmi2OK);
}

/* ------------------------------------------------------------------ FMI 3.0 */
/* The FMI 3.0 calls whose arguments differ from FMI 2.0; each runs the FMI 2.0 function
 * above (same state machine, same Python calls).  The rest is forwarded by loader.c. */
static fmi2Status b_enter_initialization_mode3(fmi2Component c, fmi3Boolean toleranceDefined,
                                               fmi3Float64 tolerance, fmi3Float64 startTime,
                                               fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *in = checked(c);
    if (in == NULL) return fmi2Error;
    /* checked here, before the slave's setup_experiment runs: both parts need Instantiated */
    if (!allowed(in, OP_ENTER_INIT, "fmi3EnterInitializationMode")) return fmi2Error;
    fmi2Status st = b_setup_experiment(c, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                       stopTime);
    return st == fmi2OK ? b_enter_initialization_mode(c) : st;
}

static fmi2Status b_do_step3(fmi2Component c, fmi3Float64 t, fmi3Float64 h,
                             fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *in = checked(c);
    if (in == NULL) return fmi2Error;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL)
        return null_argument(in, "fmi3DoStep", "an output argument (eventHandlingNeeded, "
                             "terminateSimulation, earlyReturn or lastSuccessfulTime)");
    fmi2Status st = b_do_step(c, t, h, noSetFMUStatePriorToCurrentPoint);
    /* no events, never an early return; a discarded step asks to terminate (as FMI 2.0's
     * fmi2GetBooleanStatus(fmi2Terminated) does) and names the point the FMU stayed at */
    *eventHandlingNeeded = false;
    *earlyReturn = false;
    *terminateSimulation = st == fmi2Discard || (st == fmi2OK && in->wants_terminate);
    *lastSuccessfulTime = in->last_successful;
    return st;
}

static int is_enumeration(const Instance *in, fmi3ValueReference vr) {
    return in->n_enum > 0 && bsearch(&vr, in->enum_vr, in->n_enum, sizeof vr, compare_vr) != NULL;
}

/* fmi3Get/SetInt32 take the Integers, fmi3Get/SetInt64 the Enumerations (FMI 3.0 section
 * 2.2.6.1); 1 if all of vr[] are of the kind, else logs the first that is not. */
static int integer_kind(Instance *in, const fmi3ValueReference vr[], size_t nvr, int enumeration,
                        const char *function) {
    for (size_t i = 0; vr != NULL && i < nvr; i++)
        if (is_enumeration(in, vr[i]) != enumeration) {
            logf_status(in, fmi2Error, "%s: value reference %u is %s; use %s; refused, nothing "
                        "was changed", function, (unsigned)vr[i],
                        enumeration ? "not an Enumeration" : "an Enumeration",
                        enumeration ? "fmi3Get/SetInt32" : "fmi3Get/SetInt64");
            return 0;
        }
    return 1;
}

/* fmi3GetFloat64 with the independent variable time among vr[] (fmusim records it): time is
 * the current communication point (the start time in Initialization Mode); the rest comes
 * from the slave. */
static fmi2Status get_float64_with_time(Instance *in, const fmi3ValueReference vr[], size_t nvr,
                                        fmi3Float64 values[]) {
    if (!allowed(in, OP_GET, "fmi3GetFloat64")) return fmi2Error;
    fmi3ValueReference *others = malloc(nvr * sizeof *others);
    fmi3Float64 *got = malloc(nvr * sizeof *got);
    size_t n = 0;
    fmi2Status st = fmi2OK;
    if (others == NULL || got == NULL) st = null_argument(in, "fmi3GetFloat64", "memory for the values");
    for (size_t i = 0; st == fmi2OK && i < nvr; i++)
        if ((long long)vr[i] != in->time_vr) others[n++] = vr[i];
    if (st == fmi2OK && n > 0) st = b_get_real(in, others, n, got);
    for (size_t i = 0, j = 0; st <= fmi2Warning && i < nvr; i++)
        values[i] = (long long)vr[i] == in->time_vr
                        ? (in->check_point ? in->next_point : in->start_time) : got[j++];
    free(others);
    free(got);
    return st;
}

static const char *const V3_NAMES[] = {
    "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetInt32", "fmi3SetInt32", "fmi3GetInt64",
    "fmi3SetInt64", "fmi3GetBoolean", "fmi3SetBoolean", "fmi3GetString", "fmi3SetString"};

/* fmi3Get/Set<Type> of scalar variables: nValues must equal nValueReferences (no arrays);
 * Float64 and String are passed on as they are, Int32 after the kind check, Booleans (C's
 * bool in FMI 3.0) and Int64 through an fmi2 buffer. */
static fmi2Status b_values3(fmi2Component c, MaglevValues3 access, const fmi3ValueReference vr[],
                            size_t nvr, void *values, size_t nValues) {
    Instance *in = checked(c);
    if (in == NULL) return fmi2Error;
    if ((unsigned)access > V3_SET_STRING) return fmi2Error;
    const char *function = V3_NAMES[access];
    if (nValues != nvr) {
        logf_status(in, fmi2Error, "%s: nValues = %zu but nValueReferences = %zu (every "
                    "variable of this FMU is a scalar); refused, nothing was changed", function,
                    nValues, nvr);
        return fmi2Error;
    }
    const fmi2ValueReference *v2 = vr;        /* fmi3ValueReference is fmi2ValueReference */
    switch (access) {
    case V3_GET_FLOAT64:
        for (size_t i = 0; vr != NULL && values != NULL && i < nvr; i++)
            if ((long long)vr[i] == in->time_vr) return get_float64_with_time(in, vr, nvr, values);
        return b_get_real(c, v2, nvr, values);
    case V3_SET_FLOAT64: return b_set_real(c, v2, nvr, values);
    case V3_GET_STRING: return b_get_string(c, v2, nvr, values);
    case V3_SET_STRING: return b_set_string(c, v2, nvr, values);
    case V3_GET_INT32:
        return integer_kind(in, vr, nvr, 0, function) ? b_get_integer(c, v2, nvr, values) : fmi2Error;
    case V3_SET_INT32:
        return integer_kind(in, vr, nvr, 0, function) ? b_set_integer(c, v2, nvr, values) : fmi2Error;
    default: break;
    }
    int is64 = access == V3_GET_INT64 || access == V3_SET_INT64;
    if (is64 && !integer_kind(in, vr, nvr, 1, function)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || values == NULL))
        return null_argument(in, function, vr == NULL ? "the value-reference array" : "the value array");
    int *buffer = malloc((nvr ? nvr : 1) * sizeof *buffer);
    if (buffer == NULL) return null_argument(in, function, "memory for the values");
    fmi2Status st = fmi2OK;
    in->cb.int64 = is64;
    if (access == V3_SET_INT64 || access == V3_SET_BOOLEAN) {
        for (size_t i = 0; i < nvr && st == fmi2OK; i++) {
            if (access == V3_SET_BOOLEAN) {
                buffer[i] = ((const fmi3Boolean *)values)[i] ? fmi2True : fmi2False;
            } else {
                fmi3Int64 x = ((const fmi3Int64 *)values)[i];
                if (x < INT_MIN || x > INT_MAX) {
                    logf_status(in, fmi2Error, "%s: value %lld of value reference %u is not an "
                                "item of its Enumeration; refused, nothing was changed",
                                function, (long long)x, (unsigned)vr[i]);
                    st = fmi2Error;
                }
                buffer[i] = (int)x;
            }
        }
        if (st == fmi2OK)
            st = access == V3_SET_BOOLEAN ? b_set_boolean(c, v2, nvr, buffer)
                                          : b_set_integer(c, v2, nvr, buffer);
    } else {
        st = access == V3_GET_BOOLEAN ? b_get_boolean(c, v2, nvr, buffer)
                                      : b_get_integer(c, v2, nvr, buffer);
        for (size_t i = 0; st <= fmi2Warning && i < nvr; i++) {
            if (access == V3_GET_BOOLEAN) ((fmi3Boolean *)values)[i] = buffer[i] != fmi2False;
            else ((fmi3Int64 *)values)[i] = buffer[i];
        }
    }
    in->cb.int64 = 0;
    free(buffer);
    return st;
}

/* ------------------------------------------------------------------ the table */
static const MaglevBridge TABLE = {
    MAGLEV_BRIDGE_ABI, sizeof(MaglevBridge),
    b_instantiate, b_free_instance, b_set_debug_logging, b_setup_experiment,
    b_enter_initialization_mode, b_exit_initialization_mode, b_terminate, b_reset,
    b_get_real, b_get_integer, b_get_boolean, b_get_string,
    b_set_real, b_set_integer, b_set_boolean, b_set_string,
    b_get_fmu_state, b_set_fmu_state, b_free_fmu_state,
    b_serialized_fmu_state_size, b_serialize_fmu_state, b_deserialize_fmu_state,
    b_do_step, b_get_status, b_get_real_status, b_get_integer_status, b_get_boolean_status,
    b_get_string_status, b_unsupported,
    b_instantiate3, b_enter_initialization_mode3, b_do_step3, b_values3,
};

__attribute__((visibility("default"))) const MaglevBridge *maglev_bridge_table(void) {
    return &TABLE;
}
