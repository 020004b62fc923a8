/* MembraneWing.fmu: the native FMI 2.0 co-simulation layer (binaries/linux64/MembraneWing.so).
 *
 * What it owns: the FMI calling sequence and the status of every call. It keeps a local
 * copy of every variable, so fmi2Get and fmi2Set never leave this file; it refuses
 * master mistakes with fmi2Error and leaves the instance as it was (setting an output, an
 * unknown value reference, a fixed parameter after initialisation, a value outside the
 * declared min/max, a step before initialisation or of size <= 0, a corrupt FMU state).
 * fmi2Fatal is never returned.
 *
 * What it forwards: initialisation, each step, reset and the solver part of the FMU
 * state go to a solver worker, a Python process of its own started per instance
 * (resources/MembraneWing.py, see its docstring for the line protocol) over a Unix
 * socket. The worker answers ok, warning, discard or error and every variable's value;
 * outputs are taken only from ok and warning answers, so a discarded step changes nothing.
 *
 * What it never does: load Python into the host process, install signal handlers, start
 * threads, or call exit/abort. A worker that dies or overruns twice the step's time
 * budget (plus 10 s) is killed and the call returns fmi2Error; fmi2Reset or
 * fmi2SetFMUstate start a new one.
 *
 * The FMI 2.0 types and function signatures are declared here from the FMI 2.0.x
 * standard (https://fmi-standard.org), section 2.1 and 4.2.
 */
#include <ctype.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "membrane_wing_config.h" /* MW_GUID, MW_PYTHON: written by membrane_core/fmu_build.py */

extern char **environ;

/* ------------------------------------------------------------------ FMI 2.0 types */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* ------------------------------------------------------------------ instance */
enum Mode { INSTANTIATED, INITIALISATION, STEPPING, TERMINATED, FAILED_INIT };
static const char *MODE_NAME[] = {"instantiated", "initialisation mode", "step mode", "terminated",
                                  "failed initialisation"};

typedef struct {
    char type;        /* R I B S */
    char causality;   /* p i o */
    char variability; /* f c d */
    int has_min, has_max;
    double min, max;
    char *name;
    double r; /* Real */
    int i;    /* Integer, Boolean */
    char *s;  /* String */
} Var;

typedef struct {
    char *p;
    size_t n, cap;
} Buf;

typedef struct {
    char *name;
    fmi2CallbackFunctions cb;
    int logging_on;
    char *resources;
    pid_t pid;
    int sock;
    Buf in;         /* bytes received from the worker */
    size_t in_used; /* consumed part of `in` */
    Var *vars, *starts;
    int n;
    enum Mode mode;
    double time, last_successful_time;
    fmi2Status last_step_status;
    Buf discarded; /* request line of the step last discarded */
    Buf request;
    int step_time_var; /* index of max_step_time, -1 if none */
} Instance;

typedef struct {
    uint32_t magic;
    int n;
    Var *vars;
    double time;
    enum Mode mode;
    char *solver; /* hex JSON from the worker */
} State;

#define STATE_MAGIC 0x4d575354u /* "MWST" */
#define START_TIMEOUT_MS (600 * 1000)
#define SHORT_TIMEOUT_MS (120 * 1000)

/* ------------------------------------------------------------------ small helpers */
static int buf_reserve(Buf *b, size_t extra) {
    if (b->n + extra + 1 <= b->cap) return 0;
    size_t cap = b->cap ? b->cap : 256;
    while (cap < b->n + extra + 1) cap *= 2;
    char *p = realloc(b->p, cap);
    if (!p) return -1;
    b->p = p;
    b->cap = cap;
    return 0;
}

static int buf_add(Buf *b, const char *data, size_t len) {
    if (buf_reserve(b, len)) return -1;
    memcpy(b->p + b->n, data, len);
    b->n += len;
    b->p[b->n] = 0;
    return 0;
}

static int buf_printf(Buf *b, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    int len = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    if (len < 0 || buf_reserve(b, (size_t)len)) return -1;
    va_start(ap, fmt);
    vsnprintf(b->p + b->n, (size_t)len + 1, fmt, ap);
    va_end(ap);
    b->n += (size_t)len;
    return 0;
}

static void buf_free(Buf *b) {
    free(b->p);
    b->p = NULL;
    b->n = b->cap = 0;
}

static char *dup_string(const char *s) {
    size_t len = strlen(s);
    char *d = malloc(len + 1);
    if (d) memcpy(d, s, len + 1);
    return d;
}

static int buf_hex(Buf *b, const char *s) {
    static const char digits[] = "0123456789abcdef";
    size_t len = strlen(s);
    if (!len) return buf_add(b, "-", 1);
    if (buf_reserve(b, 2 * len)) return -1;
    for (size_t k = 0; k < len; k++) {
        unsigned char c = (unsigned char)s[k];
        b->p[b->n++] = digits[c >> 4];
        b->p[b->n++] = digits[c & 15];
    }
    b->p[b->n] = 0;
    return 0;
}

/* hex token -> newly allocated string ("-" is empty); NULL when malformed */
static char *unhex(const char *token) {
    if (strcmp(token, "-") == 0) return dup_string("");
    size_t len = strlen(token);
    if (len % 2) return NULL;
    char *out = malloc(len / 2 + 1);
    if (!out) return NULL;
    for (size_t k = 0; k < len / 2; k++) {
        int hi = token[2 * k], lo = token[2 * k + 1];
        if (!isxdigit(hi) || !isxdigit(lo)) {
            free(out);
            return NULL;
        }
        hi = isdigit(hi) ? hi - '0' : tolower(hi) - 'a' + 10;
        lo = isdigit(lo) ? lo - '0' : tolower(lo) - 'a' + 10;
        out[k] = (char)(hi * 16 + lo);
    }
    out[len / 2] = 0;
    return out;
}

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* ------------------------------------------------------------------ logging */
static const char *category_of(fmi2Status s) {
    switch (s) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* Messages of status Warning and above always reach the logger (they are not debug
 * logging); OK messages only with logging on. The text goes as the format string with
 * '%' doubled, since masters that cannot expand varargs (fmpy) print the format as is. */
static void log_text(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, int logging_on,
                     fmi2Status status, const char *text) {
    if (!logger || (status == fmi2OK && !logging_on)) return;
    Buf b = {0};
    for (const char *p = text; *p; p++) {
        if (buf_add(&b, p, 1)) break;
        if (*p == '%') buf_add(&b, "%", 1);
    }
    logger(env, name ? name : "MembraneWing", status, category_of(status), b.p ? b.p : "");
    buf_free(&b);
}

static fmi2Status say(Instance *c, fmi2Status status, const char *fmt, ...) {
    char text[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    log_text(c->cb.logger, c->cb.componentEnvironment, c->name, c->logging_on, status, text);
    return status;
}

/* ------------------------------------------------------------------ the worker process */
static void stop_worker(Instance *c, int kill_now) {
    if (c->sock >= 0) {
        if (!kill_now) send(c->sock, "quit\n", 5, MSG_NOSIGNAL);
        close(c->sock);
        c->sock = -1;
    }
    if (c->pid > 0) {
        /* the worker exits on "quit" or end of file; give it 5 s, then kill it */
        double give_up = now_ms() + (kill_now ? 0 : 5000);
        for (;;) {
            pid_t r = waitpid(c->pid, NULL, WNOHANG);
            if (r == c->pid || (r < 0 && errno != EINTR)) break;
            if (now_ms() > give_up) {
                kill(c->pid, SIGKILL);
                while (waitpid(c->pid, NULL, 0) < 0 && errno == EINTR) {
                }
                break;
            }
            struct timespec ts = {0, 10 * 1000 * 1000};
            nanosleep(&ts, NULL);
        }
        c->pid = 0;
    }
    c->in.n = c->in_used = 0;
}

static int send_all(Instance *c, const char *data, size_t len) {
    while (len) {
        ssize_t k = send(c->sock, data, len, MSG_NOSIGNAL);
        if (k < 0) {
            if (errno == EINTR) continue;
            return -1;
        }
        data += k;
        len -= (size_t)k;
    }
    return 0;
}

/* Next line from the worker (valid until the next call): 0, -1 end of file or error, -2 timeout. */
static int read_line(Instance *c, int timeout_ms, char **line) {
    double deadline = timeout_ms < 0 ? 0 : now_ms() + timeout_ms;
    for (;;) {
        char *start = c->in.p + c->in_used;
        char *nl = c->in.n > c->in_used ? memchr(start, '\n', c->in.n - c->in_used) : NULL;
        if (nl) {
            *nl = 0;
            *line = start;
            c->in_used = (size_t)(nl - c->in.p) + 1;
            return 0;
        }
        if (c->in_used) {
            memmove(c->in.p, start, c->in.n - c->in_used);
            c->in.n -= c->in_used;
            c->in_used = 0;
        }
        if (buf_reserve(&c->in, 65536)) return -1;
        int wait = -1;
        if (timeout_ms >= 0) {
            double left = deadline - now_ms();
            if (left <= 0) return -2;
            wait = (int)left + 1;
        }
        struct pollfd pfd = {c->sock, POLLIN, 0};
        int r = poll(&pfd, 1, wait);
        if (r < 0 && errno == EINTR) continue;
        if (r == 0) return -2;
        if (r < 0) return -1;
        ssize_t k = read(c->sock, c->in.p + c->in.n, c->in.cap - c->in.n - 1);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return -1;
        c->in.n += (size_t)k;
    }
}

static void free_vars(Var *v, int n) {
    if (!v) return;
    for (int k = 0; k < n; k++) {
        free(v[k].name);
        free(v[k].s);
    }
    free(v);
}

/* "var T C V MIN MAX NAME START" -> v; 0 or -1 */
static int parse_var(char *line, Var *v) {
    char *tok[8];
    int n = 0;
    for (char *save = NULL, *t = strtok_r(line, " ", &save); t && n < 8; t = strtok_r(NULL, " ", &save))
        tok[n++] = t;
    if (n != 8 || strcmp(tok[0], "var")) return -1;
    memset(v, 0, sizeof *v);
    v->type = tok[1][0];
    v->causality = tok[2][0];
    v->variability = tok[3][0];
    v->has_min = strcmp(tok[4], "-") != 0;
    v->has_max = strcmp(tok[5], "-") != 0;
    v->min = v->has_min ? strtod(tok[4], NULL) : 0;
    v->max = v->has_max ? strtod(tok[5], NULL) : 0;
    v->name = unhex(tok[6]);
    if (!v->name) return -1;
    switch (v->type) {
    case 'R': v->r = strtod(tok[7], NULL); break;
    case 'I':
    case 'B': v->i = (int)strtol(tok[7], NULL, 10); break;
    case 'S': v->s = unhex(tok[7]); return v->s ? 0 : -1;
    default: return -1;
    }
    return 0;
}

static int copy_values(Var *to, const Var *from, int n) {
    for (int k = 0; k < n; k++) {
        to[k].r = from[k].r;
        to[k].i = from[k].i;
        if (to[k].type == 'S') {
            char *s = dup_string(from[k].s ? from[k].s : "");
            if (!s) return -1;
            free(to[k].s);
            to[k].s = s;
        }
    }
    return 0;
}

static Var *clone_vars(const Var *from, int n) {
    Var *v = calloc((size_t)n, sizeof *v);
    if (!v) return NULL;
    for (int k = 0; k < n; k++) {
        v[k] = from[k];
        v[k].name = dup_string(from[k].name);
        v[k].s = from[k].type == 'S' ? dup_string(from[k].s ? from[k].s : "") : NULL;
        if (!v[k].name || (from[k].type == 'S' && !v[k].s)) {
            free_vars(v, k + 1);
            return NULL;
        }
    }
    return v;
}

/* Start the worker and read its variable table (the first time) or check it (restart). */
static int start_worker(Instance *c) {
    const char *python = getenv("MEMBRANE_WING_PYTHON");
    if (!python || !*python) python = MW_PYTHON;
    if (access(python, X_OK)) {
        say(c, fmi2Error, "the Python interpreter %s recorded when the FMU was built cannot be run (%s): rebuild "
                          "the FMU on this machine, or set MEMBRANE_WING_PYTHON to a Python with numpy, scipy, "
                          "numba and meshio", python, strerror(errno));
        return -1;
    }
    Buf script = {0};
    buf_printf(&script, "%s/MembraneWing.py", c->resources);
    int sv[2];
    if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv)) {
        buf_free(&script);
        say(c, fmi2Error, "cannot create the socket to the solver worker: %s", strerror(errno));
        return -1;
    }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&fa, sv[1], 3);
    /* -E: PYTHONPATH/PYTHONHOME set for the host's own Python must not reach the worker */
    char *argv[] = {(char *)python, "-E", script.p, c->resources, NULL};
    pid_t pid;
    int err = posix_spawn(&pid, python, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(sv[1]);
    buf_free(&script);
    if (err) {
        close(sv[0]);
        say(c, fmi2Error, "cannot start the solver worker %s: %s", python, strerror(err));
        return -1;
    }
    c->pid = pid;
    c->sock = sv[0];
    c->in.n = c->in_used = 0;

    int first = c->vars == NULL, count = 0, cap = 0;
    Var *table = NULL;
    char *line;
    for (;;) {
        int r = read_line(c, START_TIMEOUT_MS, &line);
        if (r) {
            say(c, fmi2Error, r == -2 ? "the solver worker did not start within %d s" :
                              "the solver worker stopped during start-up (see its message on standard error)",
                START_TIMEOUT_MS / 1000);
            break;
        }
        if (strncmp(line, "fail ", 5) == 0) {
            char *text = unhex(line + 5);
            say(c, fmi2Error, "%s", text ? text : "the solver worker could not start");
            free(text);
            break;
        }
        if (strcmp(line, "ready") == 0) {
            if (first) {
                c->vars = table;
                c->n = count;
                return 0;
            }
            free_vars(table, count);
            if (count == c->n) return 0;
            say(c, fmi2Error, "the restarted solver worker reports %d variables, not %d", count, c->n);
            stop_worker(c, 1);
            return -1;
        }
        if (count == cap) {
            cap = cap ? 2 * cap : 64;
            Var *t = realloc(table, (size_t)cap * sizeof *t);
            if (!t) break;
            table = t;
        }
        if (parse_var(line, &table[count])) {
            free_vars(table, count + 1);
            table = NULL;
            count = 0;
            say(c, fmi2Error, "the solver worker sent a malformed variable line");
            break;
        }
        count++;
    }
    free_vars(table, count);
    stop_worker(c, 1);
    return -1;
}

/* ------------------------------------------------------------------ requests */
static int add_values(Buf *b, const Var *v, int n) {
    for (int k = 0; k < n; k++) {
        int bad = 0;
        switch (v[k].type) {
        case 'R': bad = buf_printf(b, " %.17g", v[k].r); break;
        case 'I':
        case 'B': bad = buf_printf(b, " %d", v[k].i); break;
        default: bad = buf_add(b, " ", 1) || buf_hex(b, v[k].s ? v[k].s : "");
        }
        if (bad) return -1;
    }
    return 0;
}

/* Send the request in c->request, log the worker's messages, and return the status of
 * its `end` line; the rest of that line is left in *rest. Timeout: the worker is killed. */
static fmi2Status exchange(Instance *c, int timeout_ms, const char *what, char **rest) {
    *rest = NULL;
    if (c->sock < 0)
        return say(c, fmi2Error, "%s: the solver worker is not running (it stopped or was stopped earlier); call "
                                 "fmi2Reset or fmi2SetFMUstate to start a new one", what);
    if (buf_add(&c->request, "\n", 1) || send_all(c, c->request.p, c->request.n)) {
        stop_worker(c, 1);
        return say(c, fmi2Error, "%s: the solver worker does not accept requests (it has stopped); call "
                                 "fmi2Reset or fmi2SetFMUstate to start a new one", what);
    }
    /* messages come before the end line; they take the status of the end line */
    Buf messages = {0};
    char *line;
    for (;;) {
        int r = read_line(c, timeout_ms, &line);
        if (r) {
            stop_worker(c, 1);
            buf_free(&messages);
            if (r == -2)
                return say(c, fmi2Error, "%s: the solver did not answer within %d s and was stopped; call "
                                         "fmi2Reset or fmi2SetFMUstate to go on", what, timeout_ms / 1000);
            return say(c, fmi2Error, "%s: the solver worker stopped (see standard error); call fmi2Reset or "
                                     "fmi2SetFMUstate to start a new one", what);
        }
        if (strncmp(line, "log ", 4) == 0) {
            char *level = line + 4, *hex = strchr(level, ' ');
            if (hex) {
                *hex++ = 0;
                char *text = unhex(hex);
                if (text) {
                    buf_add(&messages, level, 1); /* 'w' or 'e' */
                    buf_add(&messages, text, strlen(text) + 1);
                    free(text);
                }
            }
            continue;
        }
        if (strncmp(line, "end ", 4) == 0 || strcmp(line, "end") == 0) break;
    }
    char *word = line + 3;
    while (*word == ' ') word++;
    char *space = strchr(word, ' ');
    if (space) *space++ = 0;
    fmi2Status status = strcmp(word, "ok") == 0        ? fmi2OK
                        : strcmp(word, "warning") == 0 ? fmi2Warning
                        : strcmp(word, "discard") == 0 ? fmi2Discard
                                                       : fmi2Error;
    *rest = space ? space : line + strlen(line);
    for (size_t k = 0; k < messages.n;) {
        char level = messages.p[k];
        const char *text = messages.p + k + 1;
        fmi2Status s = level == 'w' ? fmi2Warning : (status >= fmi2Discard ? status : fmi2Warning);
        say(c, s, "%s: %s", what, text);
        k += 1 + strlen(text) + 1;
    }
    buf_free(&messages);
    return status;
}

/* The values of an `end` line -> outputs (only outputs: inputs and parameters are the master's). */
static int take_outputs(Instance *c, char *rest) {
    char *save = NULL, *tok = strtok_r(rest, " ", &save);
    for (int k = 0; k < c->n; k++, tok = strtok_r(NULL, " ", &save)) {
        if (!tok) return -1;
        Var *v = &c->vars[k];
        if (v->causality != 'o') continue;
        if (v->type == 'R') v->r = strtod(tok, NULL);
        else if (v->type == 'I' || v->type == 'B') v->i = (int)strtol(tok, NULL, 10);
    }
    return 0;
}

static int step_timeout_ms(Instance *c) {
    if (c->step_time_var < 0) return -1;
    double limit = c->vars[c->step_time_var].r;
    if (!(limit > 0)) return -1;
    double ms = (2 * limit + 10) * 1000;
    return ms > INT_MAX ? INT_MAX : (int)ms;
}

/* ------------------------------------------------------------------ argument checks */
#define CHECK_INSTANCE(c, fname)                                                                                    \
    Instance *c = (Instance *)(component);                                                                           \
    if (!c) return fmi2Error;

static fmi2Status check_refs(Instance *c, const char *fname, const fmi2ValueReference vr[], size_t nvr,
                             const void *values, char type) {
    static const char *TYPE_NAME[] = {['R'] = "Real", ['I'] = "Integer", ['B'] = "Boolean", ['S'] = "String"};
    if (nvr && (!vr || !values)) return say(c, fmi2Error, "%s: a NULL array for %zu values", fname, nvr);
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] >= (fmi2ValueReference)c->n)
            return say(c, fmi2Error, "%s: unknown value reference %u (this FMU has 0..%d); nothing done", fname,
                       vr[k], c->n - 1);
        if (c->vars[vr[k]].type != type)
            return say(c, fmi2Error, "%s: %s (value reference %u) is a %s, not a %s; nothing done", fname,
                       c->vars[vr[k]].name, vr[k], TYPE_NAME[(int)c->vars[vr[k]].type], TYPE_NAME[(int)type]);
    }
    return fmi2OK;
}

static fmi2Status check_settable(Instance *c, const char *fname, const Var *v) {
    if (v->causality == 'o')
        return say(c, fmi2Error, "%s: %s is an output of the FMU and cannot be set; nothing done", fname, v->name);
    if (v->variability == 'f' && c->mode != INSTANTIATED && c->mode != INITIALISATION)
        return say(c, fmi2Error, "%s: parameter %s is fixed: set it before fmi2ExitInitializationMode (or after "
                                 "fmi2Reset); it keeps its value", fname, v->name);
    if (c->mode == TERMINATED || c->mode == FAILED_INIT)
        return say(c, fmi2Error, "%s: %s cannot be set in %s; nothing done", fname, v->name, MODE_NAME[c->mode]);
    return fmi2OK;
}

static fmi2Status check_range(Instance *c, const char *fname, const Var *v, double x) {
    if (!isfinite(x))
        return say(c, fmi2Error, "%s: %s = %g is not a finite number; it keeps %.10g", fname, v->name, x,
                   v->type == 'R' ? v->r : (double)v->i);
    if ((v->has_min && x < v->min) || (v->has_max && x > v->max)) {
        char lo[32] = "-inf", hi[32] = "inf";
        if (v->has_min) snprintf(lo, sizeof lo, "%g", v->min);
        if (v->has_max) snprintf(hi, sizeof hi, "%g", v->max);
        return say(c, fmi2Error, "%s: %s = %g lies outside [%s, %s] (its min and max in modelDescription.xml); it "
                                 "keeps %.10g", fname, v->name, x, lo, hi, v->type == 'R' ? v->r : (double)v->i);
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ resources folder */
static char *resources_from_uri(const char *uri) {
    if (!uri || !*uri) return NULL;
    const char *path = uri;
    if (strncmp(uri, "file://", 7) == 0) {
        path = uri + 7;
        if (strncmp(path, "localhost/", 10) == 0) path += 9;
    } else if (strncmp(uri, "file:", 5) == 0) {
        path = uri + 5;
    }
    if (*path != '/') return NULL;
    char *out = malloc(strlen(path) + 1), *o = out;
    if (!out) return NULL;
    for (const char *p = path; *p; p++) {
        if (*p == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2])) {
            char hex[3] = {p[1], p[2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    while (o > out + 1 && o[-1] == '/') o--;
    *o = 0;
    return out;
}

/* resources/ next to binaries/linux64/ of this library: for masters that pass no location */
static char *resources_from_library(void) {
    Dl_info info;
    if (!dladdr((void *)resources_from_library, &info) || !info.dli_fname) return NULL;
    char *path = realpath(info.dli_fname, NULL);
    if (!path) return NULL;
    for (int up = 0; up < 3; up++) {
        char *slash = strrchr(path, '/');
        if (!slash) {
            free(path);
            return NULL;
        }
        *slash = 0;
    }
    Buf b = {0};
    buf_printf(&b, "%s/resources", path);
    free(path);
    return b.p;
}

/* ------------------------------------------------------------------ FMI functions */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static void free_instance(Instance *c) {
    stop_worker(c, 0);
    free_vars(c->vars, c->n);
    free_vars(c->starts, c->n);
    buf_free(&c->in);
    buf_free(&c->request);
    buf_free(&c->discarded);
    free(c->resources);
    free(c->name);
    free(c);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    if (fmuType != fmi2CoSimulation) {
        log_text(logger, env, instanceName, 1, fmi2Error,
                 "fmi2Instantiate: MembraneWing.fmu is a co-simulation FMU only (fmuType = fmi2CoSimulation)");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MW_GUID) != 0) {
        log_text(logger, env, instanceName, 1, fmi2Error,
                 "fmi2Instantiate: fmuGUID does not match this FMU's modelDescription.xml (" MW_GUID ")");
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->sock = -1;
    c->step_time_var = -1;
    c->name = dup_string(instanceName ? instanceName : "MembraneWing");
    if (functions) c->cb = *functions;
    c->logging_on = loggingOn != 0;
    c->resources = resources_from_uri(fmuResourceLocation);
    if (!c->resources) c->resources = resources_from_library();
    if (!c->name || !c->resources) {
        log_text(logger, env, instanceName, 1, fmi2Error,
                 "fmi2Instantiate: fmuResourceLocation is not a file:// URI of the FMU's resources folder");
        free_instance(c);
        return NULL;
    }
    if (start_worker(c) || !(c->starts = clone_vars(c->vars, c->n))) {
        say(c, fmi2Error, "fmi2Instantiate: instance %s not created", c->name);
        free_instance(c);
        return NULL;
    }
    for (int k = 0; k < c->n; k++)
        if (strcmp(c->vars[k].name, "max_step_time") == 0) c->step_time_var = k;
    c->mode = INSTANTIATED;
    c->last_step_status = fmi2OK;
    say(c, fmi2OK, "fmi2Instantiate: solver worker %d started with %d variables", (int)c->pid, c->n);
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component component) {
    if (component) free_instance((Instance *)component);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[]) {
    CHECK_INSTANCE(c, "fmi2SetDebugLogging");
    static const char *known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                  "logAll"};
    for (size_t k = 0; k < nCategories; k++) {
        int found = 0;
        for (size_t j = 0; j < sizeof known / sizeof *known; j++)
            found |= categories && categories[k] && strcmp(categories[k], known[j]) == 0;
        if (!found)
            return say(c, fmi2Error, "fmi2SetDebugLogging: unknown log category %s (known: logStatusWarning, "
                                     "logStatusDiscard, logStatusError, logStatusFatal, logAll)",
                       categories && categories[k] ? categories[k] : "(NULL)");
    }
    c->logging_on = loggingOn != 0;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK_INSTANCE(c, "fmi2SetupExperiment");
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    if (c->mode != INSTANTIATED)
        return say(c, fmi2Error, "fmi2SetupExperiment: only allowed after fmi2Instantiate or fmi2Reset, not in %s",
                   MODE_NAME[c->mode]);
    if (!isfinite(startTime)) return say(c, fmi2Error, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    c->time = c->last_successful_time = startTime;
    return fmi2OK;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    CHECK_INSTANCE(c, "fmi2EnterInitializationMode");
    if (c->mode != INSTANTIATED)
        return say(c, fmi2Error, "fmi2EnterInitializationMode: not allowed in %s", MODE_NAME[c->mode]);
    c->mode = INITIALISATION;
    return fmi2OK;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    CHECK_INSTANCE(c, "fmi2ExitInitializationMode");
    if (c->mode != INITIALISATION)
        return say(c, fmi2Error, "fmi2ExitInitializationMode: not allowed in %s (call fmi2EnterInitializationMode "
                                 "first)", MODE_NAME[c->mode]);
    c->request.n = 0;
    char *rest;
    fmi2Status s = buf_add(&c->request, "init", 4) || add_values(&c->request, c->vars, c->n)
                       ? say(c, fmi2Error, "fmi2ExitInitializationMode: out of memory")
                       : exchange(c, -1, "fmi2ExitInitializationMode", &rest);
    if (s <= fmi2Warning && take_outputs(c, rest) == 0) {
        c->mode = STEPPING;
        return s;
    }
    c->mode = FAILED_INIT;
    say(c, fmi2Error, "fmi2ExitInitializationMode: initialisation failed; the instance can be freed, or reset "
                      "and initialised again with other values");
    return fmi2Error;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component component) {
    CHECK_INSTANCE(c, "fmi2Terminate");
    if (c->mode != STEPPING && c->mode != FAILED_INIT)
        return say(c, fmi2Error, "fmi2Terminate: not allowed in %s", MODE_NAME[c->mode]);
    c->mode = TERMINATED;
    return fmi2OK;
}

EXPORT fmi2Status fmi2Reset(fmi2Component component) {
    CHECK_INSTANCE(c, "fmi2Reset");
    if (c->sock < 0 && start_worker(c)) return say(c, fmi2Error, "fmi2Reset: the solver worker could not be restarted");
    c->request.n = 0;
    char *rest;
    buf_add(&c->request, "reset", 5);
    fmi2Status s = exchange(c, SHORT_TIMEOUT_MS, "fmi2Reset", &rest);
    if (s != fmi2OK) return fmi2Error;
    if (copy_values(c->vars, c->starts, c->n)) return say(c, fmi2Error, "fmi2Reset: out of memory");
    c->mode = INSTANTIATED;
    c->time = c->last_successful_time = 0;
    c->last_step_status = fmi2OK;
    c->discarded.n = 0;
    return fmi2OK;
}

/* ---- get */
EXPORT fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    CHECK_INSTANCE(c, "fmi2GetReal");
    if (check_refs(c, "fmi2GetReal", vr, nvr, value, 'R')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) value[k] = c->vars[vr[k]].r;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Integer value[]) {
    CHECK_INSTANCE(c, "fmi2GetInteger");
    if (check_refs(c, "fmi2GetInteger", vr, nvr, value, 'I')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) value[k] = c->vars[vr[k]].i;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Boolean value[]) {
    CHECK_INSTANCE(c, "fmi2GetBoolean");
    if (check_refs(c, "fmi2GetBoolean", vr, nvr, value, 'B')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) value[k] = c->vars[vr[k]].i ? fmi2True : fmi2False;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                fmi2String value[]) {
    CHECK_INSTANCE(c, "fmi2GetString");
    if (check_refs(c, "fmi2GetString", vr, nvr, value, 'S')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) value[k] = c->vars[vr[k]].s; /* valid until the variable is set again */
    return fmi2OK;
}

/* ---- set: every value is checked before any is taken */
EXPORT fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[]) {
    CHECK_INSTANCE(c, "fmi2SetReal");
    if (check_refs(c, "fmi2SetReal", vr, nvr, value, 'R')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++)
        if (check_settable(c, "fmi2SetReal", &c->vars[vr[k]]) ||
            check_range(c, "fmi2SetReal", &c->vars[vr[k]], value[k]))
            return fmi2Error;
    for (size_t k = 0; k < nvr; k++) c->vars[vr[k]].r = value[k];
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[]) {
    CHECK_INSTANCE(c, "fmi2SetInteger");
    if (check_refs(c, "fmi2SetInteger", vr, nvr, value, 'I')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++)
        if (check_settable(c, "fmi2SetInteger", &c->vars[vr[k]]) ||
            check_range(c, "fmi2SetInteger", &c->vars[vr[k]], (double)value[k]))
            return fmi2Error;
    for (size_t k = 0; k < nvr; k++) c->vars[vr[k]].i = value[k];
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[]) {
    CHECK_INSTANCE(c, "fmi2SetBoolean");
    if (check_refs(c, "fmi2SetBoolean", vr, nvr, value, 'B')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++)
        if (check_settable(c, "fmi2SetBoolean", &c->vars[vr[k]])) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) c->vars[vr[k]].i = value[k] ? 1 : 0;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[]) {
    CHECK_INSTANCE(c, "fmi2SetString");
    if (check_refs(c, "fmi2SetString", vr, nvr, value, 'S')) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        if (check_settable(c, "fmi2SetString", &c->vars[vr[k]])) return fmi2Error;
        if (!value[k]) return say(c, fmi2Error, "fmi2SetString: %s = NULL; give a string", c->vars[vr[k]].name);
    }
    for (size_t k = 0; k < nvr; k++) {
        char *s = dup_string(value[k]);
        if (!s) return say(c, fmi2Error, "fmi2SetString: out of memory");
        free(c->vars[vr[k]].s);
        c->vars[vr[k]].s = s;
    }
    return fmi2OK;
}

/* ---- step */
EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    CHECK_INSTANCE(c, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c->mode != STEPPING)
        return say(c, fmi2Error, "fmi2DoStep: not allowed in %s (a step needs fmi2ExitInitializationMode first)",
                   MODE_NAME[c->mode]);
    if (!isfinite(currentCommunicationPoint))
        return say(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %g is not finite; nothing done",
                   currentCommunicationPoint);
    if (!(communicationStepSize > 0) || !isfinite(communicationStepSize))
        return say(c, fmi2Error, "fmi2DoStep: communicationStepSize = %g must be positive; nothing done",
                   communicationStepSize);
    c->request.n = 0;
    if (buf_printf(&c->request, "step %.17g %.17g", currentCommunicationPoint, communicationStepSize) ||
        add_values(&c->request, c->vars, c->n))
        return say(c, fmi2Error, "fmi2DoStep: out of memory");
    /* the same step with the same inputs as one just discarded would be discarded again:
     * refuse it, so that a master which repeats a discarded step does not loop for ever */
    if (c->last_step_status == fmi2Discard && c->discarded.n == c->request.n &&
        memcmp(c->discarded.p, c->request.p, c->request.n) == 0)
        return say(c, fmi2Error, "fmi2DoStep: the step at t = %g with the inputs of the step just discarded would be "
                                 "discarded again; change an input (or strict) before repeating it",
                   currentCommunicationPoint);
    c->discarded.n = 0;
    buf_add(&c->discarded, c->request.p, c->request.n);
    char *rest;
    fmi2Status s = exchange(c, step_timeout_ms(c), "fmi2DoStep", &rest);
    if (s <= fmi2Warning && take_outputs(c, rest)) s = say(c, fmi2Error, "fmi2DoStep: malformed answer of the solver");
    if (s <= fmi2Warning) {
        c->time = c->last_successful_time = currentCommunicationPoint + communicationStepSize;
    }
    c->last_step_status = s;
    return s;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component component) {
    CHECK_INSTANCE(c, "fmi2CancelStep");
    return say(c, fmi2Error, "fmi2CancelStep: no step is pending (fmi2DoStep always returns when it is done)");
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value) {
    CHECK_INSTANCE(c, "fmi2GetStatus");
    if (!value) return say(c, fmi2Error, "fmi2GetStatus: value is NULL");
    if (s == fmi2DoStepStatus) {
        *value = c->last_step_status;
        return fmi2OK;
    }
    return say(c, fmi2Discard, "fmi2GetStatus: status kind %d is not provided (only fmi2DoStepStatus)", (int)s);
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value) {
    CHECK_INSTANCE(c, "fmi2GetRealStatus");
    if (!value) return say(c, fmi2Error, "fmi2GetRealStatus: value is NULL");
    if (s == fmi2LastSuccessfulTime) {
        *value = c->last_successful_time;
        return fmi2OK;
    }
    return say(c, fmi2Discard, "fmi2GetRealStatus: status kind %d is not provided (only fmi2LastSuccessfulTime)",
               (int)s);
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK_INSTANCE(c, "fmi2GetIntegerStatus");
    (void)value;
    return say(c, fmi2Discard, "fmi2GetIntegerStatus: status kind %d is not provided", (int)s);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK_INSTANCE(c, "fmi2GetBooleanStatus");
    if (!value) return say(c, fmi2Error, "fmi2GetBooleanStatus: value is NULL");
    if (s == fmi2Terminated) {
        /* a discarded step never ends the simulation: the slave can go on with other inputs */
        *value = c->mode == FAILED_INIT ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return say(c, fmi2Discard, "fmi2GetBooleanStatus: status kind %d is not provided (only fmi2Terminated)", (int)s);
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String *value) {
    CHECK_INSTANCE(c, "fmi2GetStringStatus");
    (void)value;
    return say(c, fmi2Discard, "fmi2GetStringStatus: status kind %d is not provided", (int)s);
}

/* ---- derivatives: not provided (capability flags false in modelDescription.xml) */
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_INSTANCE(c, "fmi2SetRealInputDerivatives");
    (void)vr, (void)nvr, (void)order, (void)value;
    return say(c, fmi2Error, "fmi2SetRealInputDerivatives: not provided (canInterpolateInputs = false)");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    CHECK_INSTANCE(c, "fmi2GetRealOutputDerivatives");
    (void)vr, (void)nvr, (void)order, (void)value;
    return say(c, fmi2Error, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown[],
                                               size_t nUnknown, const fmi2ValueReference vKnown[], size_t nKnown,
                                               const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    CHECK_INSTANCE(c, "fmi2GetDirectionalDerivative");
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return say(c, fmi2Error, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = false)");
}

/* ---- FMU state: the local values plus the worker's solver state (hex JSON) */
static void free_state(State *st) {
    if (!st) return;
    free_vars(st->vars, st->n);
    free(st->solver);
    free(st);
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c, "fmi2GetFMUstate");
    if (!FMUstate) return say(c, fmi2Error, "fmi2GetFMUstate: FMUstate is NULL");
    if (c->mode == FAILED_INIT || c->mode == TERMINATED)
        return say(c, fmi2Error, "fmi2GetFMUstate: not allowed in %s", MODE_NAME[c->mode]);
    c->request.n = 0;
    buf_add(&c->request, "getstate", 8);
    char *rest;
    if (exchange(c, SHORT_TIMEOUT_MS, "fmi2GetFMUstate", &rest) != fmi2OK) return fmi2Error;
    State *st = calloc(1, sizeof *st);
    if (!st || !(st->solver = dup_string(rest)) || !(st->vars = clone_vars(c->vars, c->n))) {
        free_state(st);
        return say(c, fmi2Error, "fmi2GetFMUstate: out of memory");
    }
    st->magic = STATE_MAGIC;
    st->n = c->n;
    st->time = c->time;
    st->mode = c->mode;
    free_state((State *)*FMUstate); /* a state given back is overwritten (FMI 2.0, 2.1.8) */
    *FMUstate = st;
    return fmi2OK;
}

static fmi2Status state_fits(Instance *c, const char *fname, const State *st) {
    if (!st || st->magic != STATE_MAGIC || st->n != c->n || !st->vars || !st->solver)
        return say(c, fmi2Error, "%s: not an FMU state of this FMU; nothing done", fname);
    for (int k = 0; k < c->n; k++)
        if (st->vars[k].type != c->vars[k].type)
            return say(c, fmi2Error, "%s: the FMU state's variables differ from this FMU's; nothing done", fname);
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    CHECK_INSTANCE(c, "fmi2SetFMUstate");
    State *st = (State *)FMUstate;
    if (state_fits(c, "fmi2SetFMUstate", st)) return fmi2Error;
    if (c->sock < 0 && start_worker(c))
        return say(c, fmi2Error, "fmi2SetFMUstate: the solver worker could not be restarted");
    c->request.n = 0;
    buf_add(&c->request, "setstate ", 9);
    buf_add(&c->request, st->solver, strlen(st->solver));
    char *rest;
    if (exchange(c, SHORT_TIMEOUT_MS, "fmi2SetFMUstate", &rest) != fmi2OK) return fmi2Error;
    if (copy_values(c->vars, st->vars, c->n)) return say(c, fmi2Error, "fmi2SetFMUstate: out of memory");
    c->time = c->last_successful_time = st->time;
    c->mode = st->mode;
    c->last_step_status = fmi2OK;
    c->discarded.n = 0;
    return fmi2OK;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c, "fmi2FreeFMUstate");
    if (!FMUstate) return fmi2OK;
    if (*FMUstate && ((State *)*FMUstate)->magic != STATE_MAGIC)
        return say(c, fmi2Error, "fmi2FreeFMUstate: not an FMU state of this FMU; nothing freed");
    free_state((State *)*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized form, all little-endian as in memory on linux64:
 *   "MWFMUST1" | u64 body length | body | u64 FNV-1a hash of the GUID and body
 *   body: f64 time | i32 mode | i32 n | per variable: R f64, I/B i32, S u32 length + bytes
 *         | u32 length + solver state (hex JSON) */
static const char SERIAL_MAGIC[8] = {'M', 'W', 'F', 'M', 'U', 'S', 'T', '1'};

static uint64_t fnv1a(uint64_t h, const void *data, size_t len) {
    const unsigned char *p = data;
    for (size_t k = 0; k < len; k++) {
        h ^= p[k];
        h *= 1099511628211ull;
    }
    return h;
}

static int pack_state(const State *st, Buf *b) {
    b->n = 0;
    uint64_t zero = 0;
    int32_t mode = (int32_t)st->mode, n = st->n;
    if (buf_add(b, SERIAL_MAGIC, 8) || buf_add(b, (char *)&zero, 8) || buf_add(b, (char *)&st->time, 8) ||
        buf_add(b, (char *)&mode, 4) || buf_add(b, (char *)&n, 4))
        return -1;
    for (int k = 0; k < st->n; k++) {
        const Var *v = &st->vars[k];
        int bad;
        if (v->type == 'R') {
            bad = buf_add(b, (char *)&v->r, 8);
        } else if (v->type == 'S') {
            uint32_t len = (uint32_t)strlen(v->s ? v->s : "");
            bad = buf_add(b, (char *)&len, 4) || buf_add(b, v->s ? v->s : "", len);
        } else {
            int32_t i = v->i;
            bad = buf_add(b, (char *)&i, 4);
        }
        if (bad) return -1;
    }
    uint32_t len = (uint32_t)strlen(st->solver);
    if (buf_add(b, (char *)&len, 4) || buf_add(b, st->solver, len)) return -1;
    uint64_t body = b->n - 16;
    memcpy(b->p + 8, &body, 8);
    uint64_t h = fnv1a(fnv1a(1469598103934665603ull, MW_GUID, strlen(MW_GUID)), b->p + 16, body);
    return buf_add(b, (char *)&h, 8);
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t *size) {
    CHECK_INSTANCE(c, "fmi2SerializedFMUstateSize");
    if (!size) return say(c, fmi2Error, "fmi2SerializedFMUstateSize: size is NULL");
    if (state_fits(c, "fmi2SerializedFMUstateSize", (State *)FMUstate)) return fmi2Error;
    Buf b = {0};
    int bad = pack_state((State *)FMUstate, &b);
    *size = b.n;
    buf_free(&b);
    return bad ? say(c, fmi2Error, "fmi2SerializedFMUstateSize: out of memory") : fmi2OK;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                        size_t size) {
    CHECK_INSTANCE(c, "fmi2SerializeFMUstate");
    if (state_fits(c, "fmi2SerializeFMUstate", (State *)FMUstate)) return fmi2Error;
    if (!serializedState) return say(c, fmi2Error, "fmi2SerializeFMUstate: serializedState is NULL");
    Buf b = {0};
    if (pack_state((State *)FMUstate, &b)) {
        buf_free(&b);
        return say(c, fmi2Error, "fmi2SerializeFMUstate: out of memory");
    }
    if (size < b.n) {
        buf_free(&b);
        return say(c, fmi2Error, "fmi2SerializeFMUstate: the buffer of %zu bytes is too small (%zu needed: ask "
                                 "fmi2SerializedFMUstateSize)", size, b.n);
    }
    memcpy(serializedState, b.p, b.n);
    buf_free(&b);
    return fmi2OK;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *FMUstate) {
    CHECK_INSTANCE(c, "fmi2DeSerializeFMUstate");
    static const char *corrupt = "fmi2DeSerializeFMUstate: the serialized FMU state is corrupt or belongs to "
                                 "another FMU (%s); nothing restored";
    if (!serializedState || !FMUstate) return say(c, fmi2Error, "fmi2DeSerializeFMUstate: a NULL argument");
    const char *p = serializedState;
    uint64_t body, h;
    if (size < 16 + 8 || memcmp(p, SERIAL_MAGIC, 8)) return say(c, fmi2Error, corrupt, "no state header");
    memcpy(&body, p + 8, 8);
    if (body != size - 24) return say(c, fmi2Error, corrupt, "wrong length");
    memcpy(&h, p + 16 + body, 8);
    if (h != fnv1a(fnv1a(1469598103934665603ull, MW_GUID, strlen(MW_GUID)), p + 16, body))
        return say(c, fmi2Error, corrupt, "checksum mismatch");
    const char *q = p + 16, *end = p + 16 + body;
#define TAKE(dst, len)                                                                                               \
    do {                                                                                                             \
        if ((size_t)(end - q) < (size_t)(len)) goto bad;                                                             \
        memcpy((dst), q, (len));                                                                                     \
        q += (len);                                                                                                  \
    } while (0)
    State *st = calloc(1, sizeof *st);
    if (!st) return say(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    int32_t mode, n;
    TAKE(&st->time, 8);
    TAKE(&mode, 4);
    TAKE(&n, 4);
    if (n != c->n || mode < INSTANTIATED || mode > STEPPING) goto bad;
    st->mode = (enum Mode)mode;
    if (!(st->vars = clone_vars(c->vars, c->n))) goto bad;
    st->n = c->n;
    for (int k = 0; k < n; k++) {
        Var *v = &st->vars[k];
        if (v->type == 'R') {
            TAKE(&v->r, 8);
        } else if (v->type == 'S') {
            uint32_t len;
            TAKE(&len, 4);
            if ((size_t)(end - q) < len) goto bad;
            char *s = malloc((size_t)len + 1);
            if (!s) goto bad;
            memcpy(s, q, len);
            s[len] = 0;
            q += len;
            free(v->s);
            v->s = s;
        } else {
            int32_t i;
            TAKE(&i, 4);
            v->i = i;
        }
    }
    uint32_t len;
    TAKE(&len, 4);
    if ((size_t)(end - q) != len) goto bad;
    if (!(st->solver = malloc((size_t)len + 1))) goto bad;
    memcpy(st->solver, q, len);
    st->solver[len] = 0;
    for (uint32_t k = 0; k < len; k++)
        if (!isxdigit((unsigned char)st->solver[k]) && !(len == 1 && st->solver[k] == '-')) goto bad;
    st->magic = STATE_MAGIC;
    free_state((State *)*FMUstate);
    *FMUstate = st;
    return fmi2OK;
bad:
    free_state(st);
    return say(c, fmi2Error, corrupt, "inconsistent contents");
#undef TAKE
}
