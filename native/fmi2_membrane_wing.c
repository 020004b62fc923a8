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
 */

#include <ctype.h>
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"
#include "membrane_wing_config.h" /* MW_GUID: written by membrane_core/fmu_build.py */

const char *const MODE_NAME[] = {"instantiated", "initialisation mode", "step mode", "terminated",
                                 "failed initialisation"};

/* ------------------------------------------------------------------ argument checks */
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
                       : exchange(c, START_TIMEOUT_MS, "fmi2ExitInitializationMode", &rest);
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
