/* The native FMI 2.0 layer of MembraneWing.fmu: types and the functions its files share.
 *
 *   fmi2_membrane_wing.c  the FMI functions: calling sequence, argument checks, statuses
 *   fmu_state.c           FMU state: get, set, free, serialize (with a checksum)
 *   worker.c              the solver worker process and its line protocol
 *   text.c                growable buffers, hex encoding, messages to the master's logger
 *
 * The FMI 2.0 types and function signatures are declared here from the FMI 2.0.x
 * standard (https://fmi-standard.org), sections 2.1 and 4.2.
 */
#ifndef MEMBRANE_WING_FMI2_LAYER_H
#define MEMBRANE_WING_FMI2_LAYER_H

#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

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
extern const char *const MODE_NAME[];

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

#define CHECK_INSTANCE(c, fname)                                                                                    \
    Instance *c = (Instance *)(component);                                                                           \
    if (!c) return fmi2Error;

/* text.c */
int buf_reserve(Buf *b, size_t extra);
int buf_add(Buf *b, const char *data, size_t len);
int buf_printf(Buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void buf_free(Buf *b);
int buf_hex(Buf *b, const char *s);
char *dup_string(const char *s);
char *unhex(const char *token);
double now_ms(void);
void log_text(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name, int logging_on,
              fmi2Status status, const char *text);
fmi2Status say(Instance *c, fmi2Status status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* worker.c */
int start_worker(Instance *c);
void stop_worker(Instance *c, int kill_now);
fmi2Status exchange(Instance *c, int timeout_ms, const char *what, char **rest);
int add_values(Buf *b, const Var *v, int n);
int take_outputs(Instance *c, char *rest);
int step_timeout_ms(Instance *c);
void free_vars(Var *v, int n);
int copy_values(Var *to, const Var *from, int n);
Var *clone_vars(const Var *from, int n);

#endif
