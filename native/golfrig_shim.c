/*
 * golfrig_shim.c -- the real binary of a golfrig (pythonfmu) FMU on Linux.
 *
 * Why: pythonfmu's binary leaves every Py* symbol undefined and does not name libpython as a
 * dependency, so a host that is not a Python process cannot load it, and Python's extension
 * modules need libpython's symbols in the *global* scope (docs/fmi-notes: "Loading outside
 * Python fails").  This library is installed as binaries/linux64/<modelIdentifier>.so by
 * native/build_native.py; pythonfmu's own library is kept beside it as
 * <modelIdentifier>_pythonfmu.so ("the inner library").
 *
 * What it does, in call order:
 *
 * 1. Loading (first fmi2Instantiate).  If the process already has Python (fmpy, libcosimpy:
 *    Py_IsInitialized is found in the global scope) nothing is loaded and Python is not
 *    initialised again.  Otherwise the shim finds a Python of the FMU's minor version
 *    (resources/golfrig_python.txt "version="): $GOLFRIG_PYTHON (an interpreter, asked once
 *    with `python -I -c` for its version, shared libpython, home and standard library; an
 *    explicit choice, no fallback), else the first python<version>/python3/python on $PATH
 *    that matches, else the build-time record (libpython path and soname, interpreter,
 *    standard library, site directories); $GOLFRIG_PYTHON_LIB still names a library
 *    directly.  libpython is dlopen'ed with RTLD_GLOBAL and, if Python is not yet
 *    initialised, the shim initialises it with the chosen interpreter as program name (a
 *    venv's pyvenv.cfg is then found and its site-packages added by `site`) and its home,
 *    the recorded site directories appended to sys.path when the record was used,
 *    and no signal handlers (Py_InitializeEx(0): the host keeps its own SIGINT).  It then
 *    releases the GIL, which pythonfmu takes per call.  Python is never finalised.
 *    Then the inner library is dlopen'ed (RTLD_LOCAL) and its fmi2* functions resolved, and
 *    an exit handler is registered that releases pythonfmu's interpreter state once
 *    (pythonfmu 0.7.0 releases it twice at exit and corrupts the heap: see gr_at_exit).
 *    Any failure is logged through the host's logger and fmi2Instantiate returns NULL.
 *
 * 2. Validation, from a table generated at build time from modelDescription.xml
 *    (golfrig_model.h: value reference, type, causality, variability, initial, min, max,
 *    unit, name).  A rejected call changes nothing, returns fmi2Error and logs a message that
 *    names the variable, the value and the allowed range.  Checked: unknown value references;
 *    setting an output, calculated parameter, independent variable or constant; a fixed
 *    parameter after initialisation; non-finite Reals; values outside [min, max]; Booleans
 *    other than 0/1; NULL arrays; calls in the wrong FMI state; fmi2DoStep with a step size
 *    that is not finite and > 0, a communication point that is not the end of the previous
 *    step, or a step past the stop time.
 *
 * 3. Error containment.  When the inner library returns fmi2Error or fmi2Fatal (a Python
 *    exception), the shim returns fmi2Error, marks the inner instance as dead and never calls
 *    it again (pythonfmu has already released its Python objects; further calls, including
 *    fmi2FreeInstance, may crash).  Until fmi2Reset or fmi2FreeInstance, every call except
 *    fmi2GetStatus is refused; when the error was a call the Python layer refused (its
 *    instance is alive), fmi2Get* stay allowed too, as FMI 2.0 allows in the error state.  After fmi2Reset the instance is a fresh one: a live inner
 *    instance is reset by pythonfmu (which builds a new Python object of the slave class:
 *    start values, nothing carried over), a dead one is abandoned (never freed: a few kB
 *    per fatal error) and a new inner instance is made with the original arguments.
 *
 * 4. Leak reduction.  pythonfmu leaks ~10 kB per instantiate/free pair (measured; its reset
 *    leaks ~0.1 kB), so fmi2FreeInstance resets a live inner instance and parks it (up to
 *    GR_POOL_MAX per FMU), and fmi2Instantiate with the same resource location and
 *    visibility reuses it, whatever the instance name (the name is per-instantiate data: the
 *    shim logs under the host's name, the parked Python object keeps its first one).  The
 *    resource location repeats only when the host loads the FMU from the same folder each
 *    time (rigs.cosim.fmu_cache unzips each FMU once per process).  The shim pins itself in memory (RTLD_NODELETE) so
 *    that the pool survives a host's dlclose/dlopen; pythonfmu's library and Python stay
 *    loaded anyway.  As with a reset, the slave's module is not re-executed on reuse:
 *    module-level state would carry over (golfrig's FMUs have none).
 *
 * 5. Calls that pythonfmu cannot serve (directional derivatives, input/output derivatives,
 *    asynchronous steps) are answered here with fmi2Error and a message; the status
 *    inquiries are answered from the shim's own bookkeeping.  FMU states are forwarded and
 *    wrapped with the shim's state and time, so a restored state also restores the expected
 *    communication point.
 *
 * 6. The per-step calls without Python (issue 13).  A golfrig slave (fmu_src/runtime/fmi_glue.py,
 *    SHARED_IO) claims an I/O block of its slot (gr_io, golfrig_shim_io) while it is made;
 *    once it is initialised the shim serves setReal of inputs and reads of current outputs
 *    from that block after its own checks, and evaluates the compiled core's law the
 *    controller handed over for a read after new inputs.  See gr_io.
 *
 * Messages go to the host's logger with the instance name: errors always (category
 * logStatusError), other messages only while logging is on and, if fmi2SetDebugLogging named
 * categories, only those (logAll passes everything).  The inner instance always logs, to the
 * shim, which filters: pythonfmu with logging off would drop the Python exception's text.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <errno.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <wchar.h>

extern char **environ;

#include "golfrig_fmi2.h"
#include "golfrig_vars.h"

#define GR_EXPORT __attribute__((visibility("default")))

/* ---------------------------------------------------------------- variable table */


/* Generated by native/build_native.py: GR_MODEL_IDENTIFIER, GR_GUID, GR_VARS, GR_NVARS. */
#include "golfrig_model.h"


/* ---------------------------------------------------------------- the inner library */

typedef struct {
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                  fmi2Real);
    fmi2Status (*EnterInitializationMode)(fmi2Component);
    fmi2Status (*ExitInitializationMode)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*Reset)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*GetInteger)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*GetString)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference[], size_t,
                             const fmi2Integer[]);
    fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t,
                             const fmi2Boolean[]);
    fmi2Status (*SetString)(fmi2Component, const fmi2ValueReference[], size_t,
                            const fmi2String[]);
    fmi2Status (*GetFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SetFMUstate)(fmi2Component, fmi2FMUstate);
    fmi2Status (*FreeFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t *);
    fmi2Status (*SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
    fmi2Status (*DeSerializeFMUstate)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
} gr_inner_api;

/* The few Python C-API functions the shim calls, by dlsym (PyObject* as void*). */
typedef struct {
    int (*IsInitialized)(void);
    void (*InitializeEx)(int);
    void (*SetProgramName)(const wchar_t *); /* deprecated in 3.11, may be absent later */
    void (*SetPythonHome)(const wchar_t *);
    wchar_t *(*DecodeLocale)(const char *, size_t *);
    void *(*SaveThread)(void);
    void *(*ImportModule)(const char *);
    void *(*GetAttrString)(void *, const char *);
    void *(*DecodeFSDefault)(const char *);
    int (*SequenceContains)(void *, void *);
    int (*ListAppend)(void *, void *);
    void (*DecRef)(void *);
    void (*ErrClear)(void);
} gr_python_api;

#define GR_MAX_PATHS 32

typedef struct {
    char executable[PATH_MAX], libpython[PATH_MAX], soname[256], home[PATH_MAX];
    char stdlib[PATH_MAX]; /* directory holding os.py, checked before Py_InitializeEx */
    char version[32];      /* "3.11": the Python minor version the FMU was built with */
    char paths[GR_MAX_PATHS][PATH_MAX];
    int npaths;
    int found; /* the file was read */
} gr_config;

static pthread_mutex_t gr_load_lock = PTHREAD_MUTEX_INITIALIZER;
static int gr_loaded;          /* inner library resolved: never unloaded */
static gr_inner_api gr_inner;
static char gr_load_note[GR_MSG]; /* how Python was found (logged when logging is on) */

/* ---------------------------------------------------------------- instances */


/* The I/O block an inner instance shares with the shim (issue 13, "each check once, where
   it is cheapest"): the Python side (fmu_src/runtime/fmi_glue.py, GlueSlave) claims it while it is
   being made (golfrig_shim_io, called from the slave's __init__ inside the inner
   fmi2Instantiate or fmi2Reset), maps its inputs' and outputs' value references into it
   and, once initialised, lets the shim serve two calls without crossing into Python:
     - fmi2SetReal of inputs only (after every check below): the values go to in[],
       inputs_dirty is set (Python reads them at its next call) and, for a direct
       feedthrough model, outputs_valid is cleared;
     - fmi2GetReal/GetInteger/GetBoolean of outputs only while outputs_valid: Python wrote
       the current outputs to out[] when it computed them and clears the flag whenever they
       go stale (a step, a parameter, an FMU state, a failed computation: then the call goes
       to Python, which computes, logs and returns as it always did).
   With the compiled core (golfrig_ccore.so, loaded by the Python side), a direct
   feedthrough model may also hand over its output function: `law` is the core's
   golfrig_ccore_control_law (native/golfrig_ccore.c) and law_pc/pm/poly/prev the packed
   arguments Python made for its current parameters and previous command.  A read of
   outputs that are stale because inputs were set here (inputs_dirty) then computes them
   here, from in[], exactly as the Python side would (the same C function on the same
   values); when that function refuses or an output is not finite, nothing is stored and
   the read goes to Python, which computes, logs and reports as it always did.  Python takes
   the outputs computed here (`computed`) at its next call, with the inputs.
   Only in stepComplete with a live inner instance and `enabled` set by Python (initialised,
   no pending rejection); everything else goes to Python as before.  One block per slot
   (per inner instance): two instances share nothing.  Positions are stored + 1 (0: not
   mapped), so a zeroed block serves nothing. */
#define GR_IO_NVR 512 /* value references 0 .. GR_IO_NVR - 1 can be mapped */
#define GR_IO_N 32    /* inputs and outputs (outputs as doubles: 0/1 for Booleans) */
typedef int (*gr_law_fn)(const double th[4], const double *pc, const double *pm,
                         const double *poly, const double *prev, double *out, char *type,
                         char *msg, size_t cap);
typedef struct {
    uint32_t size;         /* sizeof(gr_io): checked by the Python side */
    int32_t enabled;       /* Python: the shim may serve the calls above */
    int32_t feedthrough;   /* Python: setting an input makes the outputs stale */
    int32_t outputs_valid; /* Python sets it with out[]; cleared by Python or the shim */
    int32_t inputs_dirty;  /* shim sets it with in[]; Python clears it when it reads them */
    int32_t computed;      /* shim: out[] computed here from in[]; Python takes and clears it */
    int32_t law_n_out;     /* Python: the outputs are the law's first law_n_out values */
    int32_t reserved;
    gr_law_fn law;         /* Python: the core's output function, or NULL */
    const double *law_pc, *law_pm, *law_poly, *law_prev; /* Python: its packed arguments */
    int16_t in_pos[GR_IO_NVR];  /* value reference -> 1 + index into in[] (Real inputs) */
    int16_t out_pos[GR_IO_NVR]; /* value reference -> 1 + index into out[] (outputs) */
    double in[GR_IO_N];
    double out[GR_IO_N];
} gr_io;


/* An inner (pythonfmu) instance and what it was made with.  The inner instance gets the
   slot, never a host pointer, as its logger environment, and libc's memory functions, so it
   can outlive the gr_inst that made it: fmi2FreeInstance parks it (after an inner fmi2Reset,
   which gives it a fresh Python object) and fmi2Instantiate with the same resource location
   and visibility takes it back (under any instance name).  pythonfmu 0.7.0 leaks ~10 kB per
   instantiate/free pair (the slave class is rebuilt and never released) but ~0.1 kB per
   reset. */
typedef struct gr_slot {
    fmi2Component inner;
    gr_io io;
    struct gr_inst *owner; /* NULL while parked or abandoned */
    char *name, *resources;
    fmi2Boolean visible;
    fmi2CallbackFunctions cb;
} gr_slot;

#define GR_POOL_MAX 4
static gr_slot *gr_pool[GR_POOL_MAX]; /* parked slots, guarded by gr_load_lock */

typedef struct gr_inst {
    gr_slot *slot;       /* NULL only if (re-)instantiation failed */
    fmi2Component inner; /* slot->inner */
    int inner_dead;      /* inner returned fmi2Error/fmi2Fatal: never call it again */
    int py_error;        /* the inner instance logged an error during the current call */
    int state;
    char *name, *guid, *resources;
    fmi2Type type;
    fmi2Boolean visible, logging_on;
    fmi2CallbackFunctions cb; /* copy of the host's callbacks */
    char categories[GR_MAX_CATEGORIES][64]; /* from fmi2SetDebugLogging; none = all */
    size_t ncategories;
    double t_expected;        /* end of the last step = next communication point [s] */
    int time_known;
    int stop_defined;
    double t_stop; /* [s] */
    fmi2Status last_step_status;
    int terminated_by_slave; /* the Python do_step returned False */
    char failure[GR_MSG];    /* why the instance is in ST_FAILED */
} gr_inst;

typedef struct {
    uint32_t magic;
    int state, time_known;
    double t_expected;
    fmi2FMUstate inner;
} gr_state_box;

#define GR_STATE_MAGIC 0x47525331u /* "GRS1" */
#define GR_STATE_HEADER 32 /* serialized: see "FMI: FMU state" (gr_put_header) */

/* Logging and the per-call checks, shared with the native FMUs (golfrig_native.c). */
#include "golfrig_checks.h"
/* The FMI functions and call checks the two layers have in common. */
#include "golfrig_fmi_common.h"

/* ---------------------------------------------------------------- logging */







/* The logger the inner (pythonfmu) instance calls.  The inner instance always runs with
   logging on, because pythonfmu 0.7.0 drops even its fatal messages (the Python exception)
   otherwise; the filtering happens here: errors always reach the host (a fatal one as
   fmi2Error, the status the shim returns), the rest only as fmi2SetDebugLogging asked.
   pythonfmu passes its messages as format strings without arguments: "%%" is read as '%'
   (golfrig's Python side escapes that way) and any other '%' literally (a Python exception's
   text is not escaped and would otherwise be read as a format directive). */
static void gr_inner_logger(fmi2ComponentEnvironment env, fmi2String instanceName,
                            fmi2Status status, fmi2String category, fmi2String message, ...) {
    const gr_slot *slot = env;
    gr_inst *g = slot ? slot->owner : NULL;
    (void)instanceName;
    if (message == NULL) return;
    if (g == NULL) { /* parked or abandoned: no host to tell but stderr */
        if (status >= fmi2Error) fprintf(stderr, "[%s] %s\n", GR_MODEL_IDENTIFIER, message);
        return;
    }
    if (status >= fmi2Error) g->py_error = 1;
    if (status < fmi2Error && !gr_wanted(g, category)) return;
    if (status == fmi2Fatal) status = fmi2Error;
    const char *cat = (category != NULL && category[0] != '\0') ? category
                      : status >= fmi2Error ? "logStatusError" : "logAll";
    char text[GR_MSG];
    size_t j = 0;
    for (size_t i = 0; message[i] != '\0' && j + 1 < sizeof text; i++) {
        if (message[i] == '%' && message[i + 1] == '%') i++;
        text[j++] = message[i];
    }
    text[j] = '\0';
    gr_emit_text(&g->cb, g->name, status, cat, text);
}



/* ---------------------------------------------------------------- loading Python */

static void gr_trim(char *s) {
    size_t n = strlen(s);
    while (n > 0 && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ')) s[--n] = '\0';
}

static void gr_copy(char *dst, size_t cap, const char *src) { snprintf(dst, cap, "%s", src); }

/* Reads resources/golfrig_python.txt: "key=value" lines, '#' comments. */
static void gr_read_config(const char *fmu_root, gr_config *cfg) {
    char file[PATH_MAX + 64], line[PATH_MAX + 32];
    memset(cfg, 0, sizeof *cfg);
    snprintf(file, sizeof file, "%s/resources/golfrig_python.txt", fmu_root);
    FILE *f = fopen(file, "r");
    if (f == NULL) return;
    cfg->found = 1;
    while (fgets(line, sizeof line, f) != NULL) {
        gr_trim(line);
        char *eq = strchr(line, '=');
        if (line[0] == '#' || eq == NULL) continue;
        *eq = '\0';
        const char *key = line, *val = eq + 1;
        if (strcmp(key, "executable") == 0) gr_copy(cfg->executable, PATH_MAX, val);
        else if (strcmp(key, "libpython") == 0) gr_copy(cfg->libpython, PATH_MAX, val);
        else if (strcmp(key, "soname") == 0) gr_copy(cfg->soname, sizeof cfg->soname, val);
        else if (strcmp(key, "home") == 0) gr_copy(cfg->home, PATH_MAX, val);
        else if (strcmp(key, "stdlib") == 0) gr_copy(cfg->stdlib, PATH_MAX, val);
        else if (strcmp(key, "version") == 0) gr_copy(cfg->version, sizeof cfg->version, val);
        else if (strcmp(key, "path") == 0 && cfg->npaths < GR_MAX_PATHS)
            gr_copy(cfg->paths[cfg->npaths++], PATH_MAX, val);
    }
    fclose(f);
}

static int gr_is_file(const char *p) {
    struct stat st;
    return p[0] != '\0' && stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

#define GR_SYM(handle, field, name) (*(void **)(&(field)) = dlsym((handle), (name)))

/* The Python the shim starts: program name, home, standard library (checked before
   Py_InitializeEx, which aborts the process without one) and whether the recorded site
   directories are appended to sys.path (only for the build-time record). */
typedef struct {
    char exe[PATH_MAX], home[PATH_MAX], stdlib[PATH_MAX];
    int use_paths;
    const char *origin; /* "$GOLFRIG_PYTHON", "PATH", "the build-time record", ... */
} gr_choice;

/* Initialises the interpreter (only called when no one else did). Returns 0 or -1 + err. */
static int gr_init_python(gr_python_api *py, const gr_config *cfg, const gr_choice *ch,
                          char *err, size_t cap) {
    const char *exe = ch->exe, *home = ch->home;

    /* Py_InitializeEx aborts the whole process when it cannot find the standard library,
       so check the cheap preconditions first and fail with a message instead. */
    if (exe[0] != '\0' && !gr_is_file(exe)) {
        snprintf(err, cap,
                 "the Python interpreter %s (%s) does not exist; set GOLFRIG_PYTHON to a "
                 "python%s with a shared libpython",
                 exe, ch->origin, cfg->version[0] ? cfg->version : "3");
        return -1;
    }
    if (ch->stdlib[0] != '\0') {
        char osfile[PATH_MAX + 8];
        snprintf(osfile, sizeof osfile, "%s/os.py", ch->stdlib);
        if (!gr_is_file(osfile)) {
            snprintf(err, cap,
                     "the Python standard library %s (%s) is missing; set GOLFRIG_PYTHON to a "
                     "python%s with its standard library",
                     ch->stdlib, ch->origin, cfg->version[0] ? cfg->version : "3");
            return -1;
        }
    }
    /* Strings handed to Py_SetProgramName/Py_SetPythonHome must outlive the interpreter:
       they are deliberately never freed. */
    if (exe[0] != '\0' && py->SetProgramName != NULL && py->DecodeLocale != NULL) {
        wchar_t *w = py->DecodeLocale(exe, NULL);
        if (w != NULL) py->SetProgramName(w);
    }
    if (home[0] != '\0' && py->SetPythonHome != NULL && py->DecodeLocale != NULL) {
        wchar_t *w = py->DecodeLocale(home, NULL);
        if (w != NULL) py->SetPythonHome(w);
    }
    py->InitializeEx(0); /* 0: leave the host's signal handlers alone */

    /* This thread holds the GIL now: append the recorded site directories to sys.path. */
    int added = 0;
    void *sys = py->ImportModule("sys");
    void *path = sys ? py->GetAttrString(sys, "path") : NULL;
    for (int i = 0; ch->use_paths && path != NULL && i < cfg->npaths; i++) {
        void *s = py->DecodeFSDefault(cfg->paths[i]);
        if (s == NULL) continue;
        if (py->SequenceContains(path, s) == 0 && py->ListAppend(path, s) == 0) added++;
        py->DecRef(s);
    }
    if (path) py->DecRef(path);
    if (sys) py->DecRef(sys);
    py->ErrClear();
    py->SaveThread(); /* release the GIL: pythonfmu takes it with PyGILState_Ensure */
    snprintf(gr_load_note + strlen(gr_load_note), sizeof gr_load_note - strlen(gr_load_note),
             "; initialised Python (program name %s%s%s, from %s), %d recorded site "
             "director%s added to sys.path",
             exe[0] ? exe : "(default)", home[0] ? ", home " : "", home, ch->origin, added,
             added == 1 ? "y" : "ies");
    return 0;
}

/* What an interpreter says about itself (``python -I -c GR_QUERY``: isolated, so no
   PYTHON* variable or user site changes the answer). */
static const char GR_QUERY[] =
    "import sys, sysconfig as s\n"
    "v = s.get_config_var\n"
    "print('version=%d.%d' % sys.version_info[:2])\n"
    "print('executable=' + sys.executable)\n"
    "print('home=' + sys.base_prefix)\n"
    "print('stdlib=' + s.get_path('stdlib'))\n"
    "print('libdir=' + (v('LIBDIR') or ''))\n"
    "print('soname=' + (v('INSTSONAME') or ''))\n"
    "print('shared=%d' % (v('Py_ENABLE_SHARED') or 0))\n";

typedef struct {
    char version[32], executable[PATH_MAX], home[PATH_MAX], stdlib[PATH_MAX];
    char libdir[PATH_MAX], soname[256];
    int shared;
} gr_answer;

/* Runs ``exe -I -c GR_QUERY`` (posix_spawn: no shell, safe in a threaded host). Returns 0,
   or -1 with why. */
static int gr_query(const char *exe, gr_answer *a, char *why, size_t cap) {
    int fd[2];
    memset(a, 0, sizeof *a);
    if (pipe(fd) != 0) {
        snprintf(why, cap, "cannot make a pipe (%s)", strerror(errno));
        return -1;
    }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    posix_spawn_file_actions_addclose(&fa, fd[1]);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    char *argv[] = {(char *)exe, (char *)"-I", (char *)"-c", (char *)GR_QUERY, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, exe, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        snprintf(why, cap, "cannot run it (%s)", strerror(rc));
        return -1;
    }
    char buf[4 * PATH_MAX + 512];
    size_t n = 0;
    for (;;) {
        ssize_t r = read(fd[0], buf + n, sizeof buf - 1 - n);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        n += (size_t)r;
        if (n == sizeof buf - 1) break;
    }
    buf[n] = '\0';
    close(fd[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    } /* ECHILD (a host ignoring SIGCHLD): the output decides */
    for (char *line = strtok(buf, "\n"); line != NULL; line = strtok(NULL, "\n")) {
        char *eq = strchr(line, '=');
        if (eq == NULL) continue;
        *eq = '\0';
        const char *k = line, *val = eq + 1;
        if (strcmp(k, "version") == 0) gr_copy(a->version, sizeof a->version, val);
        else if (strcmp(k, "executable") == 0) gr_copy(a->executable, PATH_MAX, val);
        else if (strcmp(k, "home") == 0) gr_copy(a->home, PATH_MAX, val);
        else if (strcmp(k, "stdlib") == 0) gr_copy(a->stdlib, PATH_MAX, val);
        else if (strcmp(k, "libdir") == 0) gr_copy(a->libdir, PATH_MAX, val);
        else if (strcmp(k, "soname") == 0) gr_copy(a->soname, sizeof a->soname, val);
        else if (strcmp(k, "shared") == 0) a->shared = atoi(val);
    }
    if (a->version[0] == '\0') {
        snprintf(why, cap, "it did not answer as a Python 3 interpreter");
        return -1;
    }
    return 0;
}

/* Appends "; <text>" to the list of what was tried. */
static void gr_tried(char *tried, size_t cap, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static void gr_tried(char *tried, size_t cap, const char *fmt, ...) {
    size_t n = strlen(tried);
    if (n + 3 >= cap) return;
    if (n) {
        snprintf(tried + n, cap - n, "; ");
        n += 2;
    }
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tried + n, cap - n, fmt, ap);
    va_end(ap);
}

/* An interpreter as the Python to load: asks it, checks the version against the FMU's,
   the shared library and the standard library, and dlopens its libpython (RTLD_GLOBAL).
   Returns the handle (and fills ch), or NULL with the reason appended to tried. */
static void *gr_candidate(const char *exe, const char *origin, const gr_config *cfg,
                          gr_choice *ch, char *tried, size_t cap) {
    gr_answer a;
    char why[512];
    if (!gr_is_file(exe) || access(exe, X_OK) != 0) {
        gr_tried(tried, cap, "%s %s: not an executable file", origin, exe);
        return NULL;
    }
    if (gr_query(exe, &a, why, sizeof why) != 0) {
        gr_tried(tried, cap, "%s %s: %s", origin, exe, why);
        return NULL;
    }
    if (cfg->version[0] != '\0' && strcmp(a.version, cfg->version) != 0) {
        gr_tried(tried, cap, "%s %s: Python %s, the FMU needs %s", origin, exe, a.version,
                 cfg->version);
        return NULL;
    }
    if (!a.shared || a.soname[0] == '\0') {
        gr_tried(tried, cap, "%s %s: built without a shared libpython (Py_ENABLE_SHARED = 0)",
                 origin, exe);
        return NULL;
    }
    char osfile[PATH_MAX + 8];
    snprintf(osfile, sizeof osfile, "%s/os.py", a.stdlib);
    if (!gr_is_file(osfile)) {
        gr_tried(tried, cap, "%s %s: its standard library %s is missing", origin, exe, a.stdlib);
        return NULL;
    }
    char lib[2 * PATH_MAX + 2];
    snprintf(lib, sizeof lib, "%s/%s", a.libdir, a.soname);
    const char *name = gr_is_file(lib) ? lib : a.soname; /* else the loader's search path */
    void *h = dlopen(name, RTLD_NOW | RTLD_GLOBAL);
    if (h == NULL) {
        const char *e = dlerror();
        gr_tried(tried, cap, "%s %s: cannot load %s (%s)", origin, exe, name, e ? e : "?");
        return NULL;
    }
    gr_copy(ch->exe, sizeof ch->exe, a.executable[0] ? a.executable : exe);
    gr_copy(ch->home, sizeof ch->home, a.home);
    gr_copy(ch->stdlib, sizeof ch->stdlib, a.stdlib);
    ch->use_paths = 0; /* the record's site directories are the build machine's */
    ch->origin = origin;
    snprintf(gr_load_note, sizeof gr_load_note, "Python %s from %s %s: loaded %s with "
             "RTLD_GLOBAL", a.version, origin, exe, name);
    return h;
}

/* The interpreters on $PATH named python<version>, python3, python (first match of each
   directory in order, duplicates by real path skipped). Returns the handle or NULL. */
static void *gr_search_path(const gr_config *cfg, gr_choice *ch, char *tried, size_t cap) {
    const char *env = getenv("PATH");
    if (env == NULL || env[0] == '\0') {
        gr_tried(tried, cap, "PATH: empty");
        return NULL;
    }
    char names[3][48];
    int nn = 0;
    if (cfg->version[0] != '\0') snprintf(names[nn++], sizeof names[0], "python%s",
                                          cfg->version);
    snprintf(names[nn++], sizeof names[0], "python3");
    snprintf(names[nn++], sizeof names[0], "python");
    static char seen[16][PATH_MAX]; /* guarded by gr_load_lock */
    int nseen = 0, any = 0;
    char *copy = strdup(env);
    if (copy == NULL) return NULL;
    void *h = NULL;
    for (char *save = NULL, *dir = strtok_r(copy, ":", &save); dir != NULL && h == NULL;
         dir = strtok_r(NULL, ":", &save)) {
        for (int i = 0; i < nn && h == NULL; i++) {
            char exe[PATH_MAX + 64], real[PATH_MAX];
            snprintf(exe, sizeof exe, "%s/%s", dir[0] ? dir : ".", names[i]);
            if (!gr_is_file(exe) || realpath(exe, real) == NULL) continue;
            int dup = 0;
            for (int j = 0; j < nseen; j++) dup |= strcmp(seen[j], real) == 0;
            if (dup) continue;
            if (nseen < 16) gr_copy(seen[nseen++], PATH_MAX, real);
            any = 1;
            h = gr_candidate(exe, "PATH", cfg, ch, tried, cap);
        }
    }
    free(copy);
    if (!any) gr_tried(tried, cap, "PATH: no %s, python3 or python", nn == 3 ? names[0] : "");
    return h;
}

/* Makes libpython's symbols global, initialises Python if needed. Returns 0 or -1 + err.
   Where Python comes from, in order: $GOLFRIG_PYTHON_LIB (an explicit library: only
   there, with $GOLFRIG_PYTHON_EXE/$GOLFRIG_PYTHONHOME or the record), else
   $GOLFRIG_PYTHON (an interpreter: only that one), else the first interpreter on $PATH
   of the FMU's Python version, else the build-time record. */
static int gr_load_python(const gr_config *cfg, char *err, size_t cap) {
    gr_python_api py;
    gr_choice ch;
    memset(&py, 0, sizeof py);
    memset(&ch, 0, sizeof ch);
    void *h = RTLD_DEFAULT;
    char tried[GR_MSG] = "";
    const char *need = cfg->version[0] ? cfg->version : "3";
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL) {
        snprintf(gr_load_note, sizeof gr_load_note, "Python already in this process");
    } else {
        const char *lib = getenv("GOLFRIG_PYTHON_LIB");
        const char *exe = getenv("GOLFRIG_PYTHON");
        h = NULL;
        if (lib != NULL && lib[0] != '\0') {
            /* an explicit library: no fallback behind the user's back */
            h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
            if (h == NULL) {
                const char *e = dlerror();
                snprintf(err, cap, "no Python library found: tried %s (%s), $GOLFRIG_PYTHON_LIB. "
                         "Set GOLFRIG_PYTHON_LIB to a shared libpython%s, or unset it and set "
                         "GOLFRIG_PYTHON to a python%s interpreter", lib, e ? e : "?", need,
                         need);
                return -1;
            }
            snprintf(gr_load_note, sizeof gr_load_note, "loaded $GOLFRIG_PYTHON_LIB %s with "
                     "RTLD_GLOBAL", lib);
        } else if (exe != NULL && exe[0] != '\0') {
            h = gr_candidate(exe, "$GOLFRIG_PYTHON", cfg, &ch, tried, sizeof tried);
            if (h == NULL) {
                snprintf(err, cap, "no matching Python: tried %s. Set GOLFRIG_PYTHON to a "
                         "python%s interpreter with a shared libpython", tried, need);
                return -1;
            }
        } else {
            gr_tried(tried, sizeof tried, "$GOLFRIG_PYTHON: not set");
            h = gr_search_path(cfg, &ch, tried, sizeof tried);
            const char *cands[2] = {cfg->libpython[0] ? cfg->libpython : NULL,
                                    cfg->soname[0] ? cfg->soname : NULL};
            for (int i = 0; i < 2 && h == NULL; i++) {
                if (cands[i] == NULL) continue;
                h = dlopen(cands[i], RTLD_NOW | RTLD_GLOBAL);
                if (h == NULL) {
                    const char *e = dlerror();
                    gr_tried(tried, sizeof tried, "the build-time record: %s (%s)", cands[i],
                             e ? e : "?");
                } else {
                    snprintf(gr_load_note, sizeof gr_load_note, "loaded %s (the build-time "
                             "record) with RTLD_GLOBAL", cands[i]);
                }
            }
            if (h == NULL) {
                snprintf(err, cap, "no matching Python found: tried %s.%s Set GOLFRIG_PYTHON "
                         "to a python%s interpreter with a shared libpython", tried,
                         cfg->found ? "" : " resources/golfrig_python.txt is missing.", need);
                return -1;
            }
        }
        if (ch.origin == NULL) { /* a library chosen directly: the record's interpreter */
            const char *e = getenv("GOLFRIG_PYTHON_EXE"), *hm = getenv("GOLFRIG_PYTHONHOME");
            gr_copy(ch.exe, sizeof ch.exe, e && e[0] ? e : cfg->executable);
            gr_copy(ch.home, sizeof ch.home, hm && hm[0] ? hm : cfg->home);
            if (ch.home[0] == '\0') gr_copy(ch.stdlib, sizeof ch.stdlib, cfg->stdlib);
            ch.use_paths = 1;
            ch.origin = lib && lib[0] ? "$GOLFRIG_PYTHON_LIB" : "the build-time record";
        }
    }
    GR_SYM(h, py.IsInitialized, "Py_IsInitialized");
    GR_SYM(h, py.InitializeEx, "Py_InitializeEx");
    GR_SYM(h, py.SetProgramName, "Py_SetProgramName");
    GR_SYM(h, py.SetPythonHome, "Py_SetPythonHome");
    GR_SYM(h, py.DecodeLocale, "Py_DecodeLocale");
    GR_SYM(h, py.SaveThread, "PyEval_SaveThread");
    GR_SYM(h, py.ImportModule, "PyImport_ImportModule");
    GR_SYM(h, py.GetAttrString, "PyObject_GetAttrString");
    GR_SYM(h, py.DecodeFSDefault, "PyUnicode_DecodeFSDefault");
    GR_SYM(h, py.SequenceContains, "PySequence_Contains");
    GR_SYM(h, py.ListAppend, "PyList_Append");
    GR_SYM(h, py.DecRef, "Py_DecRef");
    GR_SYM(h, py.ErrClear, "PyErr_Clear");
    if (!py.IsInitialized || !py.InitializeEx || !py.SaveThread || !py.ImportModule ||
        !py.GetAttrString || !py.DecodeFSDefault || !py.SequenceContains || !py.ListAppend ||
        !py.DecRef || !py.ErrClear) {
        snprintf(err, cap, "the Python library lacks the C-API functions the shim needs (%s)",
                 gr_load_note);
        return -1;
    }
    if (py.IsInitialized()) return 0; /* someone (the host, another FMU) already did it */
    if (gr_init_python(&py, cfg, &ch, err, cap) != 0) {
        if (tried[0] != '\0') {
            size_t n = strlen(err);
            snprintf(err + n, cap - n, " (before: %s)", tried);
        }
        return -1;
    }
    return 0;
}

/* pythonfmu 0.7.0 releases its process-wide PyState twice at exit: the C++ destructor of
   its global std::shared_ptr (an exit handler registered when the library is loaded) frees
   the control block without clearing the pointer, then the library's destructor function
   finalizePythonInterpreter() resets the same shared_ptr and decrements a counter inside
   the freed block (valgrind: "Invalid read of size 4 ... inside a block of size 128 free'd"
   in _dl_fini).  Whether that write lands on heap metadata depends on the allocator's
   state, hence the intermittent "corrupted double-linked list" / "corrupted unsorted
   chunks" abort at exit (rc 134).  The shim registers its own exit handler after loading
   the inner library, so it runs first (exit handlers run in reverse order), and calls
   finalizePythonInterpreter() once: one release, the pointer cleared, and the two later
   releases then find nothing to do. */
static void (*gr_inner_finalize)(void);

static void gr_at_exit(void) {
    void (*fin)(void) = gr_inner_finalize;
    gr_inner_finalize = NULL;
    if (fin != NULL) fin();
}

/* Loads Python and the inner library once per process. Returns 0 or -1 + err. */
static int gr_load(char *err, size_t cap) {
    pthread_mutex_lock(&gr_load_lock);
    if (gr_loaded) {
        pthread_mutex_unlock(&gr_load_lock);
        return 0;
    }
    int rc = -1;
    Dl_info info;
    char self[PATH_MAX], dir[PATH_MAX], root[PATH_MAX + 8], inner[PATH_MAX + 64];
    if (dladdr((void *)&gr_loaded, &info) == 0 || info.dli_fname == NULL ||
        realpath(info.dli_fname, self) == NULL) {
        snprintf(err, cap, "cannot find the path of the FMU's own binary (dladdr failed)");
        goto out;
    }
    /* Stay loaded after the host's dlclose: the pool and the inner library outlive it. */
    dlopen(self, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
    gr_copy(dir, sizeof dir, self);
    char *slash = strrchr(dir, '/');
    if (slash != NULL) *slash = '\0';
    snprintf(root, sizeof root, "%s/../..", dir); /* binaries/linux64/ -> FMU root */

    gr_config *cfg = calloc(1, sizeof *cfg);
    if (cfg == NULL) {
        snprintf(err, cap, "out of memory");
        goto out;
    }
    gr_read_config(root, cfg);
    int py_rc = gr_load_python(cfg, err, cap);
    free(cfg);
    if (py_rc != 0) goto out;

    snprintf(inner, sizeof inner, "%s/%s_pythonfmu.so", dir, GR_MODEL_IDENTIFIER);
    void *h = dlopen(inner, RTLD_NOW | RTLD_LOCAL);
    if (h == NULL) {
        const char *e = dlerror();
        snprintf(err, cap, "cannot load the pythonfmu library %s: %s", inner, e ? e : "?");
        goto out;
    }
    const char *missing = NULL;
#define GR_INNER(member)                                                                       \
    if (!GR_SYM(h, gr_inner.member, "fmi2" #member) && missing == NULL) missing = "fmi2" #member;
    GR_INNER(Instantiate) GR_INNER(FreeInstance)
    GR_INNER(SetupExperiment) GR_INNER(EnterInitializationMode) GR_INNER(ExitInitializationMode)
    GR_INNER(Terminate) GR_INNER(Reset) GR_INNER(GetReal) GR_INNER(GetInteger) GR_INNER(GetBoolean)
    GR_INNER(GetString) GR_INNER(SetReal) GR_INNER(SetInteger) GR_INNER(SetBoolean)
    GR_INNER(SetString) GR_INNER(GetFMUstate) GR_INNER(SetFMUstate) GR_INNER(FreeFMUstate)
    GR_INNER(SerializedFMUstateSize) GR_INNER(SerializeFMUstate) GR_INNER(DeSerializeFMUstate)
    GR_INNER(DoStep)
#undef GR_INNER
    if (missing != NULL) {
        snprintf(err, cap, "the pythonfmu library %s does not export %s", inner, missing);
        goto out; /* h stays loaded: harmless, and dlclose of pythonfmu may finalise Python */
    }
    if (GR_SYM(h, gr_inner_finalize, "finalizePythonInterpreter") != NULL)
        atexit(gr_at_exit); /* after the inner library's own exit handlers: runs before them */
    gr_loaded = 1;
    rc = 0;
out:
    pthread_mutex_unlock(&gr_load_lock);
    return rc;
}

/* ---------------------------------------------------------------- helpers */

static char *gr_strdup(const char *s) { return s ? strdup(s) : NULL; }

/* The slot whose inner instance this thread is making (inner fmi2Instantiate or fmi2Reset,
   which run the Python slave's __init__): only for golfrig_shim_io. */
static __thread gr_slot *gr_making;

/* Called by the Python slave's __init__ (ctypes): the zeroed I/O block of the inner
   instance being made, or NULL outside an inner fmi2Instantiate/fmi2Reset. */
GR_EXPORT void *golfrig_shim_io(void) {
    gr_slot *s = gr_making;
    if (s == NULL) return NULL;
    memset(&s->io, 0, sizeof s->io);
    s->io.size = (uint32_t)sizeof s->io;
    return &s->io;
}

/* gr_lookup in one comparison when the value reference is the table index (pythonfmu
   numbers its variables 0, 1, 2, ... in table order), else gr_lookup's search: the same
   variable, the same message when there is none. */
static const gr_var *gr_lookup_fast(gr_inst *g, const char *fn, int type,
                                    fmi2ValueReference vr) {
    if (vr < GR_NVARS && GR_VARS[vr].vr == vr && GR_VARS[vr].type == type) return &GR_VARS[vr];
    return gr_lookup(g, fn, type, vr);
}

/* The I/O block the shim may serve g's calls from now, or NULL. */
static gr_io *gr_fast_io(const gr_inst *g) {
    if (g->state != ST_STEP || g->inner_dead || g->slot == NULL || !g->slot->io.enabled)
        return NULL;
    return &g->slot->io;
}

/* Stale outputs of a direct feedthrough model whose inputs were set here: computed here
   with the compiled core's function Python handed over (see gr_io).  1: out[] is current
   (outputs_valid set); 0: not possible here (no function, it refused, a non-finite
   output), the read goes to Python. */
static int gr_io_compute(gr_io *io) {
    if (io->law == NULL || !io->inputs_dirty || io->law_n_out <= 0 || io->law_n_out > 16)
        return 0;
    double out[32];
    char type[64], msg[256];
    if (io->law(io->in, io->law_pc, io->law_pm, io->law_poly, io->law_prev, out, type, msg,
                sizeof msg) != 0)
        return 0;
    for (int i = 0; i < io->law_n_out; i++)
        if (!isfinite(out[i])) return 0;
    memcpy(io->out, out, (size_t)io->law_n_out * sizeof out[0]);
    io->computed = 1;
    io->outputs_valid = 1;
    return 1;
}

static fmi2Status gr_inner_reset(gr_slot *slot) {
    gr_making = slot;
    fmi2Status s = gr_inner.Reset(slot->inner);
    gr_making = NULL;
    return s;
}



/* Translates an inner status.  An inner fmi2Error/fmi2Fatal kills the inner instance (the
   pythonfmu wrapper has dropped its Python objects); an error *logged* by the Python side
   with a non-error status (golfrig's fmu_src.runtime.fmi_glue refuses a call that way and keeps its
   state) stops the instance too, but its inner instance stays usable for fmi2Reset. */
static fmi2Status gr_result(gr_inst *g, const char *fn, fmi2Status s) {
    const int logged = g->py_error;
    g->py_error = 0;
    if (s == fmi2OK || s == fmi2Warning || s == fmi2Discard) {
        if (!logged) return s;
        g->state = ST_FAILED;
        snprintf(g->failure, sizeof g->failure, "the Python layer logged an error in %s", fn);
        return gr_error(g, "%s: the Python layer (pythonfmu) logged the error above and "
                           "returned %s, reported here as fmi2Error; the instance is stopped "
                           "and refuses further calls until fmi2Reset or fmi2FreeInstance",
                        fn, gr_status_name(s));
    }
    g->inner_dead = 1;
    g->state = ST_FAILED;
    snprintf(g->failure, sizeof g->failure, "the Python layer returned %s from %s",
             gr_status_name(s), fn);
    return gr_error(g, "%s: the Python layer (pythonfmu) returned %s, reported here as "
                       "fmi2Error; the instance is stopped and refuses further calls until "
                       "fmi2Reset or fmi2FreeInstance",
                    fn, gr_status_name(s));
}






static int gr_same(const char *a, const char *b) {
    return (a == NULL || b == NULL) ? a == b : strcmp(a, b) == 0;
}

/* Gives g an inner instance: a parked one made with the same resource location and
   visibility, else a new one.  The instance name is not compared: it is per-instantiate data
   that only the shim uses (every message goes out under g->name, see gr_inner_logger;
   golfrig's Python slaves never read pythonfmu's instance_name), and a master that gives
   each instance a unique name must still get the parked one.  The inner instance always logs
   (see gr_inner_logger).  Returns 0 or -1. */
static int gr_attach(gr_inst *g) {
    gr_slot *slot = NULL;
    pthread_mutex_lock(&gr_load_lock);
    for (int i = 0; i < GR_POOL_MAX && slot == NULL; i++) {
        gr_slot *p = gr_pool[i];
        if (p && p->visible == g->visible && gr_same(p->resources, g->resources)) {
            slot = p;
            gr_pool[i] = NULL;
        }
    }
    pthread_mutex_unlock(&gr_load_lock);
    if (slot == NULL) {
        slot = calloc(1, sizeof *slot);
        if (slot == NULL) return -1;
        slot->name = gr_strdup(g->name);
        slot->resources = gr_strdup(g->resources);
        slot->visible = g->visible;
        slot->cb.logger = gr_inner_logger;
        slot->cb.allocateMemory = calloc;
        slot->cb.freeMemory = free;
        slot->cb.componentEnvironment = slot;
        slot->owner = g;
        gr_making = slot;
        slot->inner = gr_inner.Instantiate(slot->name, fmi2CoSimulation, GR_GUID,
                                           slot->resources, &slot->cb, slot->visible, fmi2True);
        gr_making = NULL;
        if (slot->inner == NULL) {
            free(slot->name);
            free(slot->resources);
            free(slot);
            return -1;
        }
    }
    slot->owner = g;
    g->slot = slot;
    g->inner = slot->inner;
    g->inner_dead = 0;
    g->py_error = 0; /* messages of pythonfmu's own instantiation were shown already */
    return 0;
}

/* Takes the inner instance away from g.  keep: reset it and park it for reuse, if it is alive
   and the pool has room; otherwise it is freed, or abandoned if dead (never called again). */
static void gr_detach(gr_inst *g, int keep) {
    gr_slot *slot = g->slot;
    g->slot = NULL;
    g->inner = NULL;
    if (slot == NULL) return;
    if (g->inner_dead) { /* pythonfmu already released its Python objects: do not touch */
        slot->owner = NULL;
        return; /* the slot stays allocated: the dead inner instance still points to it */
    }
    if (keep) {
        fmi2Status s = gr_inner_reset(slot); /* fresh Python object, same class */
        if (s >= fmi2Error || g->py_error) {
            slot->owner = NULL;
            return;
        }
        slot->owner = NULL;
        pthread_mutex_lock(&gr_load_lock);
        for (int i = 0; i < GR_POOL_MAX && slot != NULL; i++)
            if (gr_pool[i] == NULL) {
                gr_pool[i] = slot;
                slot = NULL;
            }
        pthread_mutex_unlock(&gr_load_lock);
        if (slot == NULL) return;
    }
    slot->owner = NULL;
    gr_inner.FreeInstance(slot->inner);
    free(slot->name);
    free(slot->resources);
    free(slot);
}

static void gr_free_strings(gr_inst *g) {
    free(g->name);
    free(g->guid);
    free(g->resources);
}

/* ---------------------------------------------------------------- FMI: life cycle */

GR_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                        fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                        const fmi2CallbackFunctions *functions,
                                        fmi2Boolean visible, fmi2Boolean loggingOn) {
    char err[GR_MSG];
    const char *name = instanceName ? instanceName : GR_MODEL_IDENTIFIER;
    if (gr_check_instantiate(name, fmuType, fmuGUID, functions)) return NULL;
    if (gr_load(err, sizeof err) != 0) {
        gr_cb_error(functions, name, "fmi2Instantiate: %s", err);
        return NULL;
    }
    gr_inst *g = calloc(1, sizeof *g);
    if (g == NULL) {
        gr_cb_error(functions, name, "fmi2Instantiate: out of memory");
        return NULL;
    }
    g->name = gr_strdup(name);
    g->guid = gr_strdup(fmuGUID);
    g->resources = gr_strdup(fmuResourceLocation);
    g->type = fmuType;
    g->visible = visible;
    g->logging_on = loggingOn ? fmi2True : fmi2False;
    g->cb = *functions;
    g->state = ST_INSTANTIATED;
    g->last_step_status = fmi2OK;
    if (gr_attach(g) != 0) {
        gr_cb_error(functions, name, "fmi2Instantiate: pythonfmu could not instantiate %s "
                    "(see its messages above; %s)", GR_MODEL_IDENTIFIER, gr_load_note);
        gr_free_strings(g);
        free(g);
        return NULL;
    }
    gr_info(g, "golfrig shim: %s", gr_load_note);
    return g;
}

GR_EXPORT void fmi2FreeInstance(fmi2Component c) {
    gr_inst *g = c;
    if (g == NULL) return;
    gr_detach(g, 1);
    gr_free_strings(g);
    free(g);
}

GR_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    gr_inst *g = c;
    if (g == NULL) return gr_error(NULL, "fmi2Reset called with a NULL instance");
    /* A reset instance is a fresh one: pythonfmu's own reset builds a new Python object of the
       slave class (measured: same start values, ~0.1 kB leak instead of ~10 kB for a new
       instance).  A dead inner instance is abandoned and a new one made. */
    int fresh = 0;
    if (g->slot != NULL && !g->inner_dead) {
        fresh = gr_inner_reset(g->slot) <= fmi2Warning && !g->py_error;
        g->py_error = 0;
        if (!fresh) g->inner_dead = 1;
    }
    if (!fresh) {
        gr_detach(g, 0);
        fresh = gr_attach(g) == 0;
    }
    gr_reset_run(g);
    if (!fresh) {
        g->state = ST_FAILED;
        g->inner_dead = 1; /* no inner instance: nothing may be forwarded */
        snprintf(g->failure, sizeof g->failure, "fmi2Reset could not re-instantiate");
        return gr_error(g, "fmi2Reset: pythonfmu could not instantiate %s again",
                        GR_MODEL_IDENTIFIER);
    }
    return fmi2OK;
}

GR_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                         fmi2Real tolerance, fmi2Real startTime,
                                         fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    gr_inst *g = c;
    const char *fn = "fmi2SetupExperiment";
    if (gr_check_setup(g, fn, toleranceDefined, tolerance, startTime, stopTimeDefined,
                       stopTime) != fmi2OK)
        return fmi2Error;
    fmi2Status s = gr_result(g, fn, gr_inner.SetupExperiment(g->inner, toleranceDefined,
                                                             tolerance, startTime,
                                                             stopTimeDefined, stopTime));
    if (s <= fmi2Warning) gr_setup_done(g, startTime, stopTimeDefined, stopTime);
    return s;
}

GR_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    fmi2Status s = gr_result(g, "fmi2EnterInitializationMode",
                             gr_inner.EnterInitializationMode(g->inner));
    if (s <= fmi2Warning) g->state = ST_INIT;
    return s;
}

GR_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    fmi2Status s = gr_result(g, "fmi2ExitInitializationMode",
                             gr_inner.ExitInitializationMode(g->inner));
    if (s <= fmi2Warning) g->state = ST_STEP;
    return s;
}

GR_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    gr_inst *g = c;
    if (gr_guard(g, "fmi2Terminate", ST_STEP)) return fmi2Error;
    fmi2Status s = gr_result(g, "fmi2Terminate", gr_inner.Terminate(g->inner));
    if (s <= fmi2Discard) g->state = ST_TERMINATED;
    return s;
}

/* ---------------------------------------------------------------- FMI: get */

/* Outputs only, while the Python side's published outputs are current: from the I/O block
   (after the same checks), else forwarded. */
#define GR_GETTER(Type, ctype, typecode, convert)                                              \
    GR_EXPORT fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[],         \
                                       size_t nvr, ctype value[]) {                            \
        gr_inst *g = c;                                                                        \
        const char *fn = "fmi2Get" #Type;                                                      \
        /* FMI 2.0 lets a master read values in the error state (diagnostics); allowed   \
           while the inner instance is alive (a refused call, not a Python exception) */ \
        const int diag = g != NULL && g->state == ST_FAILED && !g->inner_dead;             \
        if (gr_check_get(g, fn, diag, vr, nvr, value)) return fmi2Error;                      \
        gr_io *io = gr_fast_io(g);                                                             \
        int fast = io != NULL;                                                                 \
        for (size_t i = 0; i < nvr; i++) {                                                     \
            if (gr_lookup_fast(g, fn, typecode, vr[i]) == NULL) return fmi2Error;                   \
            if (fast && !(vr[i] < GR_IO_NVR && io->out_pos[vr[i]] > 0 &&                      \
                          io->out_pos[vr[i]] <= GR_IO_N))                                  \
                fast = 0;                                                              \
        }                                                                                      \
        if (fast && (io->outputs_valid || gr_io_compute(io))) {                                \
            for (size_t i = 0; i < nvr; i++) {                                                 \
                const double x = io->out[io->out_pos[vr[i]] - 1];                              \
                value[i] = convert;                                                            \
            }                                                                                  \
            return fmi2OK;                                                                     \
        }                                                                                      \
        return gr_result(g, fn, gr_inner.Get##Type(g->inner, vr, nvr, value));                 \
    }

#define GR_GETTER_SLOW(Type, ctype, typecode)                                                  \
    GR_EXPORT fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[],         \
                                       size_t nvr, ctype value[]) {                            \
        gr_inst *g = c;                                                                        \
        const char *fn = "fmi2Get" #Type;                                                      \
        const int diag = g != NULL && g->state == ST_FAILED && !g->inner_dead;                 \
        if (gr_check_get(g, fn, diag, vr, nvr, value)) return fmi2Error;                      \
        for (size_t i = 0; i < nvr; i++)                                                       \
            if (gr_lookup_fast(g, fn, typecode, vr[i]) == NULL) return fmi2Error;                   \
        return gr_result(g, fn, gr_inner.Get##Type(g->inner, vr, nvr, value));                 \
    }

GR_GETTER(Real, fmi2Real, GR_REAL, x)
GR_GETTER(Integer, fmi2Integer, GR_INTEGER, (fmi2Integer)x)
GR_GETTER(Boolean, fmi2Boolean, GR_BOOLEAN, x != 0.0 ? fmi2True : fmi2False)
GR_GETTER_SLOW(String, fmi2String, GR_STRING)

/* ---------------------------------------------------------------- FMI: set */

GR_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Real value[]) {
    gr_inst *g = c;
    const char *fn = "fmi2SetReal";
    if (gr_check_set(g, fn, vr, nvr, value)) return fmi2Error;
    gr_io *io = gr_fast_io(g);
    int fast = io != NULL;
    for (size_t i = 0; i < nvr; i++) {
        const gr_var *v = gr_lookup_fast(g, fn, GR_REAL, vr[i]);
        if (v == NULL || gr_settable(g, fn, v) || gr_check_number(g, fn, v, value[i]))
            return fmi2Error;
        if (fast && !(vr[i] < GR_IO_NVR && io->in_pos[vr[i]] > 0 && io->in_pos[vr[i]] <= GR_IO_N))
            fast = 0;
    }
    if (fast) { /* inputs only, every one checked: into the I/O block (see gr_io) */
        for (size_t i = 0; i < nvr; i++) io->in[io->in_pos[vr[i]] - 1] = value[i];
        io->inputs_dirty = 1;
        io->computed = 0; /* out[] was computed from the inputs before these */
        if (io->feedthrough) io->outputs_valid = 0;
        return fmi2OK;
    }
    return gr_result(g, fn, gr_inner.SetReal(g->inner, vr, nvr, value));
}

GR_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                    const fmi2Integer value[]) {
    gr_inst *g = c;
    const char *fn = "fmi2SetInteger";
    if (gr_check_set(g, fn, vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const gr_var *v = gr_lookup_fast(g, fn, GR_INTEGER, vr[i]);
        if (v == NULL || gr_settable(g, fn, v) || gr_check_number(g, fn, v, (double)value[i]))
            return fmi2Error;
    }
    return gr_result(g, fn, gr_inner.SetInteger(g->inner, vr, nvr, value));
}

GR_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                    const fmi2Boolean value[]) {
    gr_inst *g = c;
    const char *fn = "fmi2SetBoolean";
    if (gr_check_set(g, fn, vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const gr_var *v = gr_lookup_fast(g, fn, GR_BOOLEAN, vr[i]);
        if (v == NULL || gr_settable(g, fn, v)) return fmi2Error;
        if (value[i] != fmi2True && value[i] != fmi2False)
            return gr_error(g, "%s: %s = %d is not a Boolean; allowed values fmi2False (0) and "
                               "fmi2True (1)",
                            fn, v->name, value[i]);
    }
    return gr_result(g, fn, gr_inner.SetBoolean(g->inner, vr, nvr, value));
}

GR_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2String value[]) {
    gr_inst *g = c;
    const char *fn = "fmi2SetString";
    if (gr_check_set(g, fn, vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const gr_var *v = gr_lookup_fast(g, fn, GR_STRING, vr[i]);
        if (v == NULL || gr_settable(g, fn, v)) return fmi2Error;
        if (value[i] == NULL) return gr_error(g, "%s: %s = NULL is not a string", fn, v->name);
    }
    return gr_result(g, fn, gr_inner.SetString(g->inner, vr, nvr, value));
}

/* ---------------------------------------------------------------- FMI: FMU state */

/* A serialized state is GR_STATE_HEADER bytes of the shim's own, then the inner (pythonfmu)
   state, which golfrig's Python side frames again (magic, version, length, CRC-32 and a
   field-by-field check: fmu_src/runtime/fmi_glue.py).  The shim's header, little endian:
       0  uint32 magic "GRS2"          4  int32 FMI state        8  int32 time_known
      12  uint32 CRC-32 of the payload 16  double t_expected [s] 24  uint64 payload length
   fmi2DeSerializeFMUstate checks all of it before any byte reaches Python: pythonfmu 0.7.0
   turns a Python exception on garbage into fmi2Fatal and passes the exception's text (with
   the bytes in it) to the logger as a printf format (a "%n" in it crashed the process). */
#define GR_SER_MAGIC 0x47525332u /* "GRS2" */


GR_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    gr_inst *g = c;
    const char *fn = "fmi2GetFMUstate";
    gr_state_box *b = gr_state_target(g, fn, FMUstate, GR_STATE_MAGIC, sizeof *b);
    if (b == NULL) return fmi2Error;
    if (b->inner != NULL) { /* overwrite an existing state: drop the old Python object */
        fmi2Status s = gr_result(g, fn, gr_inner.FreeFMUstate(g->inner, &b->inner));
        if (s > fmi2Warning) return s;
        b->inner = NULL;
    }
    fmi2Status s = gr_result(g, fn, gr_inner.GetFMUstate(g->inner, &b->inner));
    if (s > fmi2Warning) {
        if (*FMUstate == NULL) free(b);
        return s;
    }
    b->magic = GR_STATE_MAGIC;
    b->state = g->state;
    b->time_known = g->time_known;
    b->t_expected = g->t_expected;
    *FMUstate = b;
    return s;
}

GR_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    gr_inst *g = c;
    const char *fn = "fmi2SetFMUstate";
    /* FMI 2.0 (fmi2Error): "it can be tried to restart the simulation from a formerly stored
       FMU state by calling fmi2SetFMUstate".  Allowed in the error state while the inner
       instance is alive (the Python side refused a call and kept its state); after a Python
       exception (inner_dead) only fmi2Reset and fmi2FreeInstance remain. */
    const int recover = g != NULL && g->state == ST_FAILED && !g->inner_dead && g->slot != NULL;
    if (!recover && gr_guard(g, fn, ST_ANY_LIVE)) return fmi2Error;
    gr_state_box *b = gr_state_of(g, fn, FMUstate, GR_STATE_MAGIC);
    if (b == NULL) return fmi2Error;
    fmi2Status s = gr_result(g, fn, gr_inner.SetFMUstate(g->inner, b->inner));
    if (s <= fmi2Warning) {
        g->state = b->state;
        g->time_known = b->time_known;
        g->t_expected = b->t_expected;
        if (recover) gr_recovered(g); /* the refused call is undone: so is its status */
    }
    return s;
}

GR_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    gr_inst *g = c;
    const char *fn = "fmi2FreeFMUstate";
    void *box = NULL;
    const int r = gr_state_to_free(g, fn, FMUstate, GR_STATE_MAGIC, &box);
    if (r <= 0) return r < 0 ? fmi2Error : fmi2OK;
    gr_state_box *b = box;
    fmi2Status s = gr_result(g, fn, gr_inner.FreeFMUstate(g->inner, &b->inner));
    b->magic = 0;
    free(b);
    *FMUstate = NULL;
    return s;
}

GR_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate,
                                                size_t *size) {
    gr_inst *g = c;
    const char *fn = "fmi2SerializedFMUstateSize";
    gr_state_box *b = gr_live_state(g, fn, FMUstate, GR_STATE_MAGIC);
    if (b == NULL) return fmi2Error;
    if (size == NULL) return gr_error(g, "%s: size is NULL", fn);
    size_t n = 0;
    fmi2Status s = gr_result(g, fn, gr_inner.SerializedFMUstateSize(g->inner, b->inner, &n));
    if (s <= fmi2Warning) *size = n + GR_STATE_HEADER;
    return s;
}

GR_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                           fmi2Byte serializedState[], size_t size) {
    gr_inst *g = c;
    const char *fn = "fmi2SerializeFMUstate";
    gr_state_box *b = gr_live_state(g, fn, FMUstate, GR_STATE_MAGIC);
    if (b == NULL) return fmi2Error;
    size_t n = 0;
    fmi2Status s = gr_result(g, fn, gr_inner.SerializedFMUstateSize(g->inner, b->inner, &n));
    if (s > fmi2Warning) return s;
    if (serializedState == NULL || size < n + GR_STATE_HEADER)
        return gr_error(g, "%s: buffer is NULL or smaller than fmi2SerializedFMUstateSize, %zu "
                           "bytes (size = %zu)", fn, n + GR_STATE_HEADER, size);
    unsigned char *payload = (unsigned char *)serializedState + GR_STATE_HEADER;
    s = gr_result(g, fn, gr_inner.SerializeFMUstate(g->inner, b->inner, (fmi2Byte *)payload, n));
    if (s > fmi2Warning) return s;
    uint32_t u32[2] = {GR_SER_MAGIC, 0};
    int32_t i32[2] = {b->state, b->time_known};
    uint32_t crc = gr_crc32(payload, n);
    uint64_t len = n;
    memcpy(serializedState, &u32[0], 4);
    memcpy(serializedState + 4, i32, 8);
    memcpy(serializedState + 12, &crc, 4);
    memcpy(serializedState + 16, &b->t_expected, 8);
    memcpy(serializedState + 24, &len, 8);
    memset(payload + n, 0, size - GR_STATE_HEADER - n); /* a larger buffer: defined bytes */
    return s;
}

/* Why `bytes` are not a state this FMU serialized (NULL if they are): header and CRC. */
static const char *gr_bad_state_bytes(const fmi2Byte bytes[], size_t size, char *why,
                                      size_t cap) {
    uint32_t magic, crc;
    int32_t st[2];
    uint64_t len;
    double t;
    if (bytes == NULL) return "the byte array is NULL";
    if (size < GR_STATE_HEADER) {
        snprintf(why, cap, "%zu bytes is shorter than the %d-byte header", size,
                 GR_STATE_HEADER);
        return why;
    }
    memcpy(&magic, bytes, 4);
    memcpy(st, bytes + 4, 8);
    memcpy(&crc, bytes + 12, 4);
    memcpy(&t, bytes + 16, 8);
    memcpy(&len, bytes + 24, 8);
    if (magic != GR_SER_MAGIC) {
        snprintf(why, cap, "the magic number is 0x%08x, not 0x%08x (\"GRS2\")", magic,
                 GR_SER_MAGIC);
        return why;
    }
    if (!(st[0] == ST_INSTANTIATED || st[0] == ST_INIT || st[0] == ST_STEP ||
          st[0] == ST_TERMINATED) || (st[1] != 0 && st[1] != 1) ||
        (st[1] == 1 && !isfinite(t))) {
        snprintf(why, cap, "the header's FMI state %d, time flag %d or time %g is not valid",
                 (int)st[0], (int)st[1], t);
        return why;
    }
    if (len > size - GR_STATE_HEADER) {
        snprintf(why, cap, "the header announces a %llu-byte payload, %zu bytes follow it "
                           "(truncated)", (unsigned long long)len, size - GR_STATE_HEADER);
        return why;
    }
    uint32_t actual = gr_crc32((const unsigned char *)bytes + GR_STATE_HEADER, (size_t)len);
    if (actual != crc) {
        snprintf(why, cap, "the payload's CRC-32 is 0x%08x, the header says 0x%08x "
                           "(corrupted)", actual, crc);
        return why;
    }
    return NULL;
}

GR_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                             size_t size, fmi2FMUstate *FMUstate) {
    gr_inst *g = c;
    const char *fn = "fmi2DeSerializeFMUstate";
    if (gr_check_state_out(g, fn, FMUstate)) return fmi2Error;
    char why[160];
    const char *bad = gr_bad_state_bytes(serializedState, size, why, sizeof why);
    if (bad != NULL)
        return gr_error(g, "%s: the %zu bytes are not a state serialized by this FMU: %s; "
                           "nothing restored, the instance is unchanged", fn, size, bad);
    gr_state_box *b = calloc(1, sizeof *b);
    if (b == NULL) return gr_error(g, "%s: out of memory", fn);
    uint64_t len;
    int32_t st[2];
    memcpy(st, serializedState + 4, 8);
    memcpy(&len, serializedState + 24, 8);
    fmi2Status s = gr_result(g, fn, gr_inner.DeSerializeFMUstate(
                                        g->inner, serializedState + GR_STATE_HEADER,
                                        (size_t)len, &b->inner));
    if (s > fmi2Warning) {
        free(b);
        return s;
    }
    b->magic = GR_STATE_MAGIC;
    b->state = st[0];
    b->time_known = st[1];
    memcpy(&b->t_expected, serializedState + 16, 8);
    *FMUstate = b;
    return s;
}

/* ---------------------------------------------------------------- FMI: stepping */

GR_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                fmi2Real communicationStepSize,
                                fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    gr_inst *g = c;
    const char *fn = "fmi2DoStep";
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (gr_check_step(g, fn, t, h) != fmi2OK) return fmi2Error;
    fmi2Status s = gr_inner.DoStep(g->inner, t, h, noSetFMUStatePriorToCurrentPoint);
    g->last_step_status = s;
    s = gr_result(g, fn, s);
    if (s <= fmi2Discard) {
        g->t_expected = t + h;
        g->time_known = 1;
        if (s == fmi2Discard) {
            g->terminated_by_slave = 1;
            gr_info(g, "%s: the model asked to end the simulation at t = %.17g s", fn, t + h);
        }
    }
    return s;
}
