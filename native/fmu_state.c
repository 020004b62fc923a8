/* FMU state: the layer's copy of every variable plus the worker's solver state (hex
 * JSON: shape, last inputs, step count). The serialized form carries a length, the GUID
 * in its hash and an FNV-1a checksum, so a corrupt or foreign state is refused. */
#include <ctype.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"
#include "membrane_wing_config.h" /* MW_GUID */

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
