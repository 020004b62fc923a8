/* The solver worker: one Python process per instance (resources/MembraneWing.py, whose
 * docstring gives the line protocol), reached over a Unix socket on its descriptor 3. */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "fmi2_layer.h"
#include "membrane_wing_config.h" /* MW_PYTHON: written by membrane_core/fmu_build.py */

extern char **environ;

void stop_worker(Instance *c, int kill_now) {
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

void free_vars(Var *v, int n) {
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

int copy_values(Var *to, const Var *from, int n) {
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

Var *clone_vars(const Var *from, int n) {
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
int start_worker(Instance *c) {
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
    /* a process group of its own: Ctrl-C in the master's terminal is the master's to handle */
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    posix_spawnattr_setpgroup(&attr, 0);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP);
    /* -E: PYTHONPATH/PYTHONHOME set for the host's own Python must not reach the worker */
    char *argv[] = {(char *)python, "-E", script.p, c->resources, NULL};
    pid_t pid;
    int err = posix_spawn(&pid, python, &fa, &attr, argv, environ);
    posix_spawnattr_destroy(&attr);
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
int add_values(Buf *b, const Var *v, int n) {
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
fmi2Status exchange(Instance *c, int timeout_ms, const char *what, char **rest) {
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
int take_outputs(Instance *c, char *rest) {
    int tokens = 0;
    for (char *p = rest; *p;) {
        while (*p == ' ') p++;
        if (!*p) break;
        tokens++;
        while (*p && *p != ' ') p++;
    }
    if (tokens != c->n) return -1; /* nothing taken from a malformed answer */
    char *save = NULL, *tok = strtok_r(rest, " ", &save);
    for (int k = 0; k < c->n; k++, tok = strtok_r(NULL, " ", &save)) {
        Var *v = &c->vars[k];
        if (v->causality != 'o') continue;
        if (v->type == 'R') v->r = strtod(tok, NULL);
        else if (v->type == 'I' || v->type == 'B') v->i = (int)strtol(tok, NULL, 10);
    }
    return 0;
}

int step_timeout_ms(Instance *c) {
    if (c->step_time_var < 0) return -1;
    double limit = c->vars[c->step_time_var].r;
    if (!(limit > 0)) return -1;
    double ms = (2 * limit + 10) * 1000;
    return ms > INT_MAX ? INT_MAX : (int)ms;
}
