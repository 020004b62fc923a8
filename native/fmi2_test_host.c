/* A plain C master for MembraneWing.fmu: dlopen the FMU's library, instantiate, initialise,
 * step, refuse two master mistakes, free, unload. No Python anywhere in this process.
 *
 *   fmi2_test_host UNZIPPED_FMU_DIR GUID AWA_VR DRIVE_VR [STEPS]
 *
 * Prints one line per step "step K AWA drive status" and exits 0 only when every call
 * returned what the FMI 2.0 standard asks for. It also round-trips the FMU state through
 * its serialized form and offers a truncated and a bit-flipped copy, so that a run under
 * valgrind covers the state parser. tests/test_fmi_native.py compiles and runs it.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Component;
typedef unsigned int ValueReference;
enum { OK, WARNING, DISCARD, ERROR, FATAL };
typedef void (*Logger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} Callbacks;

static void logger(void *env, const char *name, int status, const char *category, const char *message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name, status, category);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

#define FAIL(...)                                                                                                    \
    do {                                                                                                             \
        fprintf(stderr, "host: " __VA_ARGS__);                                                                      \
        fputc('\n', stderr);                                                                                         \
        return 1;                                                                                                    \
    } while (0)

int main(int argc, char **argv) {
    if (argc < 5) FAIL("usage: %s UNZIPPED_FMU_DIR GUID AWA_VR DRIVE_VR [STEPS]", argv[0]);
    const char *dir = argv[1], *guid = argv[2];
    ValueReference awa = (ValueReference)atoi(argv[3]), drive = (ValueReference)atoi(argv[4]);
    int steps = argc > 5 ? atoi(argv[5]) : 10;
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/MembraneWing.so", dir);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);

    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) FAIL("dlopen failed: %s", dlerror());
    typedef Component (*Instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    Instantiate instantiate = (Instantiate)dlsym(lib, "fmi2Instantiate");
    void (*free_instance)(Component) = (void (*)(Component))dlsym(lib, "fmi2FreeInstance");
    int (*setup)(Component, int, double, double, int, double) =
        (int (*)(Component, int, double, double, int, double))dlsym(lib, "fmi2SetupExperiment");
    int (*enter)(Component) = (int (*)(Component))dlsym(lib, "fmi2EnterInitializationMode");
    int (*exit_init)(Component) = (int (*)(Component))dlsym(lib, "fmi2ExitInitializationMode");
    int (*terminate)(Component) = (int (*)(Component))dlsym(lib, "fmi2Terminate");
    int (*set_real)(Component, const ValueReference *, size_t, const double *) =
        (int (*)(Component, const ValueReference *, size_t, const double *))dlsym(lib, "fmi2SetReal");
    int (*get_real)(Component, const ValueReference *, size_t, double *) =
        (int (*)(Component, const ValueReference *, size_t, double *))dlsym(lib, "fmi2GetReal");
    int (*do_step)(Component, double, double, int) = (int (*)(Component, double, double, int))dlsym(lib, "fmi2DoStep");
    int (*get_state)(Component, void **) = (int (*)(Component, void **))dlsym(lib, "fmi2GetFMUstate");
    int (*set_state)(Component, void *) = (int (*)(Component, void *))dlsym(lib, "fmi2SetFMUstate");
    int (*free_state)(Component, void **) = (int (*)(Component, void **))dlsym(lib, "fmi2FreeFMUstate");
    int (*state_size)(Component, void *, size_t *) =
        (int (*)(Component, void *, size_t *))dlsym(lib, "fmi2SerializedFMUstateSize");
    int (*serialize)(Component, void *, char *, size_t) =
        (int (*)(Component, void *, char *, size_t))dlsym(lib, "fmi2SerializeFMUstate");
    int (*deserialize)(Component, const char *, size_t, void **) =
        (int (*)(Component, const char *, size_t, void **))dlsym(lib, "fmi2DeSerializeFMUstate");
    if (!instantiate || !free_instance || !setup || !enter || !exit_init || !terminate || !set_real || !get_real ||
        !do_step || !get_state || !set_state || !free_state || !state_size || !serialize || !deserialize)
        FAIL("a function is missing: %s", dlerror());

    Callbacks cb = {logger, calloc, free, NULL, NULL};
    Component c = instantiate("host", 1 /* fmi2CoSimulation */, guid, uri, &cb, 0, 0);
    if (!c) FAIL("fmi2Instantiate returned NULL");
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) != OK || enter(c) != OK || exit_init(c) != OK) FAIL("initialisation failed");

    /* master mistakes: Error, and the instance goes on */
    double x = 1.0;
    ValueReference unknown = 100000;
    if (set_real(c, &drive, 1, &x) != ERROR) FAIL("setting an output did not return fmi2Error");
    if (set_real(c, &unknown, 1, &x) != ERROR) FAIL("an unknown value reference did not return fmi2Error");
    if (do_step(c, 0.0, 0.0, 1) != ERROR) FAIL("a step of size 0 did not return fmi2Error");

    for (int k = 0; k < steps; k++) {
        double angle = 35.0 + (k % 2), value = 0.0;
        if (set_real(c, &awa, 1, &angle) != OK) FAIL("fmi2SetReal(AWA) failed");
        int status = do_step(c, (double)k, 1.0, 1);
        if (status != OK) FAIL("fmi2DoStep %d returned %d", k, status);
        if (get_real(c, &drive, 1, &value) != OK) FAIL("fmi2GetReal(drive) failed");
        printf("step %d %.1f %.17g %d\n", k, angle, value, status);
    }
    /* the FMU state: serialize, refuse damaged copies, restore */
    void *state = NULL, *restored = NULL;
    size_t size = 0;
    if (get_state(c, &state) != OK || state_size(c, state, &size) != OK || size < 24) FAIL("fmi2GetFMUstate failed");
    char *blob = (char *)malloc(size);
    if (!blob || serialize(c, state, blob, size) != OK) FAIL("fmi2SerializeFMUstate failed");
    if (deserialize(c, blob, size - 1, &restored) != ERROR || restored) FAIL("a truncated state was accepted");
    blob[size / 2] ^= 1;
    if (deserialize(c, blob, size, &restored) != ERROR || restored) FAIL("a bit-flipped state was accepted");
    blob[size / 2] ^= 1;
    if (deserialize(c, blob, size, &restored) != OK || set_state(c, restored) != OK) FAIL("the state did not restore");
    free(blob);
    if (free_state(c, &state) != OK || free_state(c, &restored) != OK || state || restored)
        FAIL("fmi2FreeFMUstate failed");
    if (terminate(c) != OK) FAIL("fmi2Terminate failed");
    free_instance(c);
    if (dlclose(lib)) FAIL("dlclose failed: %s", dlerror());
    return 0;
}
