/* The FMU's binary (binaries/<platform>/<model identifier>.so): pythonfmu 0.7.0's wrapper,
 * shipped beside it as libpythonfmu-export.so, behind this thin layer that passes every FMI
 * 2.0 call through and fixes one: fmi2Instantiate's resource location.
 *
 * FMI 2.0 gives the resources folder as a URI (RFC 3986), so a host percent-encodes every
 * byte of the path outside a small ASCII set: FMPy's "file:///tmp/t%C3%A9/resources" for a
 * TMPDIR with an "é" in it. pythonfmu 0.7.0 decodes only "%20", looks for its Python code in
 * a folder that does not exist and then calls a null class: a segfault inside
 * fmi2Instantiate, in any host. Here the URI is decoded (file:///path, file://localhost/path,
 * file:/path; a plain absolute path is taken as it is) and pythonfmu gets "file://" and the
 * real path. A location this layer cannot turn into an existing resources folder, or a path
 * pythonfmu would still misread (one holding "%20", which it turns into a space), is refused
 * with an error logged through the host's logger: fmi2Instantiate returns NULL, as FMI says.
 *
 * The wrapper is loaded from this library's own folder, once (RTLD_LOCAL, never unloaded:
 * pythonfmu cannot be), and every other function is looked up in it on its first call.
 * docs/fmi/index.md and docs/reliability.md ("Security"); built by components/fmi/build.py. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define WRAPPER "libpythonfmu-export.so"

typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status;     /* fmi2OK = 0 ... fmi2Error = 3, fmi2Fatal = 4 */
typedef int fmi2Type;
typedef int fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define FMI2_ERROR 3

static void* wrapper = NULL;
static char wrapper_error[PATH_MAX + 256];

static void* load_wrapper(void) {
    Dl_info info;
    char path[PATH_MAX];
    const char* slash;
    size_t n;
    if (wrapper != NULL)
        return wrapper;
    if (!dladdr((void*)&load_wrapper, &info) || info.dli_fname == NULL) {
        snprintf(wrapper_error, sizeof wrapper_error, "cannot find the FMU's binaries folder");
        return NULL;
    }
    slash = strrchr(info.dli_fname, '/');
    n = slash ? (size_t)(slash - info.dli_fname) : 0;
    if (n + 1 + strlen(WRAPPER) + 1 > sizeof path) {
        snprintf(wrapper_error, sizeof wrapper_error, "the FMU's binaries folder path is too long");
        return NULL;
    }
    snprintf(path, sizeof path, "%.*s/%s", (int)n, slash ? info.dli_fname : ".", WRAPPER);
    wrapper = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (wrapper == NULL)
        snprintf(wrapper_error, sizeof wrapper_error, "cannot load %s: %s", path, dlerror());
    return wrapper;
}

static void* lookup(const char* name) {
    void* lib = load_wrapper();
    return lib ? dlsym(lib, name) : NULL;
}

static int hex(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* The filesystem path of a resource location (malloc'ed), or NULL with *why set. */
static char* resource_path(const char* location, const char** why) {
    const char* p = location;
    char* out;
    size_t i = 0;
    if (location == NULL) {
        *why = "no resource location was given";
        return NULL;
    }
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {                 /* an authority: empty or localhost */
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0)
                p += 9;
            else if (*p != '/') {
                *why = "it names a host other than this one";
                return NULL;
            }
        }
        if (*p != '/') {
            *why = "it is not an absolute file URI";
            return NULL;
        }
        out = malloc(strlen(p) + 1);
        if (out == NULL) {
            *why = "out of memory";
            return NULL;
        }
        while (*p) {
            if (p[0] == '%' && hex(p[1]) >= 0 && hex(p[2]) >= 0) {
                out[i++] = (char)(hex(p[1]) * 16 + hex(p[2]));
                p += 3;
            } else {
                out[i++] = *p++;
            }
        }
        out[i] = '\0';
        if (strlen(out) != i) {
            free(out);
            *why = "it encodes a NUL byte";
            return NULL;
        }
        return out;
    }
    if (*p == '/') {                                    /* a plain path (not a URI): as it is */
        out = strdup(p);
        if (out == NULL)
            *why = "out of memory";
        return out;
    }
    *why = "it is not a file URI";
    return NULL;
}

static void refuse(const fmi2CallbackFunctions* functions, fmi2String instanceName, const char* message) {
    if (functions != NULL && functions->logger != NULL)
        functions->logger(functions->componentEnvironment, instanceName, FMI2_ERROR, "logStatusError", "%s", message);
    else
        fprintf(stderr, "%s\n", message);
}

typedef fmi2Component (*instantiate_t)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions*,
                                       fmi2Boolean, fmi2Boolean);

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    instantiate_t real = (instantiate_t)lookup("fmi2Instantiate");
    const char* why = NULL;
    char* path;
    char* uri;
    char* probe;
    char message[2 * PATH_MAX + 512];
    fmi2Component component;
    if (real == NULL) {
        snprintf(message, sizeof message, "%s: %s", instanceName ? instanceName : "FMU",
                 wrapper_error[0] ? wrapper_error : "the wrapper has no fmi2Instantiate");
        refuse(functions, instanceName, message);
        return NULL;
    }
    path = resource_path(fmuResourceLocation, &why);
    if (path != NULL && strstr(path, "%20") != NULL) {
        why = "the path holds \"%20\", which pythonfmu 0.7 turns into a space: rename that folder";
        free(path);
        path = NULL;
    }
    if (path != NULL) {
        probe = malloc(strlen(path) + sizeof "/slavemodule.txt");
        if (probe != NULL) {
            sprintf(probe, "%s/slavemodule.txt", path);
            if (access(probe, R_OK) != 0)
                why = "it is not this FMU's resources folder (it has no readable slavemodule.txt)";
            free(probe);
        }
        if (why != NULL) {
            free(path);
            path = NULL;
        }
    }
    if (path == NULL) {
        snprintf(message, sizeof message, "%s: cannot use the resource location %.*s: %s",
                 instanceName ? instanceName : "FMU", PATH_MAX, fmuResourceLocation ? fmuResourceLocation : "(null)",
                 why ? why : "unknown reason");
        refuse(functions, instanceName, message);
        return NULL;
    }
    uri = malloc(strlen(path) + sizeof "file://");
    if (uri == NULL) {
        free(path);
        refuse(functions, instanceName, "out of memory");
        return NULL;
    }
    sprintf(uri, "file://%s", path);
    component = real(instanceName, fmuType, fmuGUID, uri, functions, visible, loggingOn);
    free(uri);
    free(path);
    return component;
}

/* Every other function: looked up once, then called straight through. */
#define FORWARD(name, params, args)                                                  \
    fmi2Status name params {                                                         \
        static fmi2Status(*real) params = NULL;                                      \
        if (real == NULL)                                                            \
            real = (fmi2Status(*) params)lookup(#name);                              \
        return real ? real args : FMI2_ERROR;                                        \
    }

const char* fmi2GetTypesPlatform(void) {
    static const char* (*real)(void) = NULL;
    if (real == NULL)
        real = (const char* (*)(void))lookup("fmi2GetTypesPlatform");
    return real ? real() : "default";
}

const char* fmi2GetVersion(void) {
    static const char* (*real)(void) = NULL;
    if (real == NULL)
        real = (const char* (*)(void))lookup("fmi2GetVersion");
    return real ? real() : "2.0";
}

void fmi2FreeInstance(fmi2Component c) {
    static void (*real)(fmi2Component) = NULL;
    if (real == NULL)
        real = (void (*)(fmi2Component))lookup("fmi2FreeInstance");
    if (real)
        real(c);
}

FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]),
        (c, on, n, categories))
FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance, fmi2Real start,
                              fmi2Boolean stop_defined, fmi2Real stop),
        (c, tolerance_defined, tolerance, start, stop_defined, stop))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]), (c, vr, n, value))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]),
        (c, vr, n, value))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]),
        (c, vr, n, value))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]),
        (c, vr, n, value))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]),
        (c, vr, n, value))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]),
        (c, vr, n, value))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]),
        (c, vr, n, value))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]),
        (c, vr, n, value))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate* state), (c, state))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate state), (c, state))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* state), (c, state))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate state, size_t* size), (c, state, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size),
        (c, state, bytes, size))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state),
        (c, bytes, size, state))
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference unknowns[], size_t n_unknowns,
                                       const fmi2ValueReference knowns[], size_t n_knowns, const fmi2Real dv_known[],
                                       fmi2Real dv_unknown[]),
        (c, unknowns, n_unknowns, knowns, n_knowns, dv_known, dv_unknown))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer order[], const fmi2Real value[]),
        (c, vr, n, order, value))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], fmi2Real value[]),
        (c, vr, n, order, value))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state), (c, t, h, no_prior_state))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Status* value), (c, kind, value))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Real* value), (c, kind, value))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Integer* value), (c, kind, value))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Boolean* value), (c, kind, value))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2String* value), (c, kind, value))
