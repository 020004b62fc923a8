/* Growable buffers, hex encoding and the messages to the master's logger. */
#include <ctype.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2_layer.h"

int buf_reserve(Buf *b, size_t extra) {
    if (b->n + extra + 1 <= b->cap) return 0;
    size_t cap = b->cap ? b->cap : 256;
    while (cap < b->n + extra + 1) cap *= 2;
    char *p = realloc(b->p, cap);
    if (!p) return -1;
    b->p = p;
    b->cap = cap;
    return 0;
}

int buf_add(Buf *b, const char *data, size_t len) {
    if (buf_reserve(b, len)) return -1;
    memcpy(b->p + b->n, data, len);
    b->n += len;
    b->p[b->n] = 0;
    return 0;
}

int buf_printf(Buf *b, const char *fmt, ...) {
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

void buf_free(Buf *b) {
    free(b->p);
    b->p = NULL;
    b->n = b->cap = 0;
}

char *dup_string(const char *s) {
    size_t len = strlen(s);
    char *d = malloc(len + 1);
    if (d) memcpy(d, s, len + 1);
    return d;
}

int buf_hex(Buf *b, const char *s) {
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
char *unhex(const char *token) {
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

double now_ms(void) {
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
void log_text(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, int logging_on,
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

fmi2Status say(Instance *c, fmi2Status status, const char *fmt, ...) {
    char text[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    log_text(c->cb.logger, c->cb.componentEnvironment, c->name, c->logging_on, status, text);
    return status;
}
