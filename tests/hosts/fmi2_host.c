/* A plain FMI 2.0 co-simulation host in C, to check that the FMUs run in a master that is
 * not FMPy and not Python.
 *
 *     fmi2_host WIRING OUT.csv [INIT.csv]
 *
 * WIRING is a text file written by tests/hosts/wiring.py from a checked System: the
 * experiment, the instances (unzipped FMU folder, model identifier, GUID), the parameters
 * (type, value reference, value), the connections as value-reference pairs, and the
 * exchanges of one communication step as the project's master makes them (phase-1 visits:
 * set some inputs, read some outputs; phase-2 late inputs; the record list). OUT.csv gets one
 * row per communication point t_k = start + k h, k = 0 .. n; INIT.csv (optional) one row of
 * the recorded values read in Initialization Mode. A wiring file with "peek" lines makes it
 * a host that reads outputs before it sets the inputs too (OMSimulator reads every output
 * after each step for its result file, then exchanges): at each communication point those
 * outputs are read first and their values dropped.
 *
 * Only FMI 2.0 functions are called: per instance dlopen(binaries/linux64/<id>.so),
 * fmi2Instantiate, fmi2SetupExperiment, fmi2EnterInitializationMode, the parameters
 * (fmi2SetReal/Integer/Boolean/String), one exchange in Initialization Mode (the file's
 * init_visit/init_late, by default the step's visits and late inputs: with Gauss-Seidel visits
 * every input then holds its source's initial value), fmi2ExitInitializationMode; per
 * communication point phase 1 (visits
 * in order: fmi2SetReal/Integer/Boolean of the inputs whose sources were read,
 * fmi2GetReal/Integer/Boolean of the outputs), the record, phase 2 (fmi2Set... of the remaining
 * inputs), phase 3 (fmi2DoStep of every instance); then fmi2Terminate and fmi2FreeInstance (FMI2_HOST_EXIT=no-free skips the
 * latter, =no-terminate both), and main returns. Nothing specific to one FMU generator is
 * called and no library is unloaded.
 *
 * A call returning fmi2Discard, fmi2Error or fmi2Fatal stops the run with a message naming
 * the instance, the function and the time; the rows written so far stay in OUT.csv, every
 * instance is terminated and freed (one that returned Error or Fatal only freed, as FMI 2.0
 * allows), and the exit code is 1. A bad wiring file or a library
 * that cannot be loaded gives exit code 2.
 *
 * Wiring format: whitespace-separated tokens, one record per line, strings percent-encoded
 * (no whitespace inside a token; "%00" is the empty string):
 *
 *     fmi2_host_wiring 1
 *     experiment START STOP STEP N_STEPS
 *     instance NAME MODEL_IDENTIFIER GUID UNZIPPED_DIR         (indices 0, 1, ... in order)
 *     parameter I real|integer|boolean|string VR VALUE
 *     connection SRC_I SRC_VR DST_I DST_VR
 *     visit I N_IN IN_VR... N_OUT OUT_VR...
 *     late I N IN_VR...
 *     init_visit I N_IN IN_VR... N_OUT OUT_VR...   (optional: the Initialization Mode exchange,
 *     init_late I N IN_VR...                        if it differs from the step's)
 *     record I VR NAME
 *     peek I N OUT_VR...      (optional: outputs read, and dropped, before phase 1)
 *
 * A VR of a connection, visit, late, init_*, record or peek line is the value reference of
 * a Real, or of an Integer prefixed "i" or a Boolean prefixed "b" (i12, b40): FMI 2.0 value
 * references are unique per type only. Values are held as doubles (a Boolean's true: 1).
 *
 * Build: cc -O2 -I<fmpy>/c-code fmi2_host.c -o fmi2_host -ldl
 * Run:   LD_PRELOAD=<libpython3.x.so> PYTHONPATH=<site-packages with numpy, scipy, casadi>
 *        ./fmi2_host wiring.txt out.csv
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#define FAIL_FMI 1
#define FAIL_SETUP 2

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2GetIntegerTYPE *getInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2SetStringTYPE *setString;
    fmi2DoStepTYPE *doStep;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *freeInstance;
} Api;

typedef struct {
    char *name, *model, *guid, *dir;
    void *lib;
    Api api;
    fmi2Component c;
    int failed;       /* a call returned Discard, Error or Fatal */
    int broken;       /* Error or Fatal: FMI 2.0 allows only fmi2FreeInstance */
} Instance;

typedef struct { int inst; char type; unsigned vr; double real; int integer; char *string; } Parameter;
typedef struct { int src, src_vr, dst, dst_vr; char src_type, dst_type; } Connection;

/* One block of one instance: inputs to set (value references and the slots of their
 * sources) or outputs to read (value references and the slots they are stored in). */
typedef struct {
    int inst;
    int n;
    fmi2ValueReference *vr;
    char *type;       /* per element: 'r' Real, 'i' Integer, 'b' Boolean */
    int *slot;        /* inputs: the source's slot per input; outputs: the slot per output */
    double *buf;
    fmi2ValueReference *tvr;   /* the value references and values of one type's elements */
    double *rbuf;
    int *ibuf;
} Block;

typedef struct { int inst; unsigned vr; char type; char *name; int slot; } Record;

static Instance *inst; static int n_inst;
static Parameter *par; static int n_par;
static Connection *con; static int n_con;
typedef struct {                                   /* the exchanges of one step */
    Block *vin, *vout; int n_visit;                /* per visit: its inputs and outputs */
    Block *late; int n_late;
} Exchange;
static Exchange step_x, init_x;                    /* init_x: empty unless the file has one */
static Block *peek; static int n_peek;             /* read before phase 1, values dropped */
static Record *rec; static int n_rec;
static double *values; static int n_values;
static double t_start, t_stop, h; static long n_steps;

static const char *status_name(fmi2Status s) {
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return (s >= 0 && s <= 5) ? names[s] : "unknown";
}

/* The message is printed as given: pythonfmu formats it itself (a '%' in it is text). */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    if (status < fmi2Warning && !getenv("FMI2_HOST_VERBOSE")) return;
    fprintf(stderr, "[%s] %s (%s): %s\n", status_name(status), name ? name : "?",
            category ? category : "", message ? message : "");
}

static void *xrealloc(void *p, size_t n) {
    void *q = realloc(p, n ? n : 1);
    if (!q) { fprintf(stderr, "fmi2_host: out of memory\n"); exit(FAIL_SETUP); }
    return q;
}

#define PUSH(array, count) (array = xrealloc(array, sizeof *array * (size_t)(count + 1)), &array[count++])

static char *decode(const char *s) {
    size_t n = strlen(s);
    char *out = xrealloc(NULL, n + 1), *o = out;
    for (size_t i = 0; i < n; i++) {
        if (s[i] == '%' && i + 2 < n + 1 && s[i + 1] && s[i + 2]) {
            char hex[3] = {s[i + 1], s[i + 2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            i += 2;
        } else {
            *o++ = s[i];
        }
    }
    *o = 0;
    return out;
}

static FILE *wiring; static const char *wiring_name;

static void bad_wiring(const char *what) {
    fprintf(stderr, "fmi2_host: %s: bad wiring file: %s\n", wiring_name, what);
    exit(FAIL_SETUP);
}

static char *token(void) {
    char buf[8192];
    if (fscanf(wiring, "%8191s", buf) != 1) bad_wiring("unexpected end of file");
    return decode(buf);
}

static long integer(void) {
    char *s = token(), *end;
    long v = strtol(s, &end, 10);
    if (*end) bad_wiring("expected an integer");
    free(s);
    return v;
}

static double real(void) {
    char *s = token(), *end;
    double v = strtod(s, &end);
    if (*end) bad_wiring("expected a number");
    free(s);
    return v;
}

/* A VR token: a Real's value reference, or an Integer's prefixed "i", a Boolean's "b". */
static unsigned typed_vr(char *type) {
    char *s = token(), *p = s, *end;
    *type = 'r';
    if (*p == 'i' || *p == 'b') *type = *p++;
    long v = strtol(p, &end, 10);
    if (*end || end == p || v < 0) bad_wiring("expected a value reference (VR, iVR or bVR)");
    free(s);
    return (unsigned)v;
}

static int instance_index(void) {
    long i = integer();
    if (i < 0 || i >= n_inst) bad_wiring("instance index out of range");
    return (int)i;
}

static void read_vrs(Block *b, int inst_index) {
    b->inst = inst_index;
    b->n = (int)integer();
    if (b->n < 0) bad_wiring("negative count");
    b->vr = xrealloc(NULL, sizeof *b->vr * (size_t)b->n);
    b->type = xrealloc(NULL, (size_t)b->n + 1);
    b->slot = xrealloc(NULL, sizeof *b->slot * (size_t)(b->n + 1));
    b->buf = xrealloc(NULL, sizeof *b->buf * (size_t)b->n);
    b->tvr = xrealloc(NULL, sizeof *b->tvr * (size_t)b->n);
    b->rbuf = xrealloc(NULL, sizeof *b->rbuf * (size_t)b->n);
    b->ibuf = xrealloc(NULL, sizeof *b->ibuf * (size_t)b->n);
    for (int k = 0; k < b->n; k++) b->vr[k] = (fmi2ValueReference)typed_vr(&b->type[k]);
}

static void read_wiring(void) {
    char *kw = token();
    if (strcmp(kw, "fmi2_host_wiring") != 0 || integer() != 1) bad_wiring("not a version-1 wiring file");
    free(kw);
    char buf[64];
    while (fscanf(wiring, "%63s", buf) == 1) {
        if (!strcmp(buf, "experiment")) {
            t_start = real(); t_stop = real(); h = real(); n_steps = integer();
        } else if (!strcmp(buf, "instance")) {
            Instance *x = PUSH(inst, n_inst);
            memset(x, 0, sizeof *x);
            x->name = token(); x->model = token(); x->guid = token(); x->dir = token();
        } else if (!strcmp(buf, "parameter")) {
            Parameter *p = PUSH(par, n_par);
            memset(p, 0, sizeof *p);
            p->inst = instance_index();
            char *type = token();
            p->type = type[0];
            p->vr = (unsigned)integer();
            if (p->type == 'r') p->real = real();
            else if (p->type == 'i' || p->type == 'b') p->integer = (int)integer();
            else if (p->type == 's') p->string = token();
            else bad_wiring("unknown parameter type");
            free(type);
        } else if (!strcmp(buf, "connection")) {
            Connection *c = PUSH(con, n_con);
            c->src = instance_index(); c->src_vr = (int)typed_vr(&c->src_type);
            c->dst = instance_index(); c->dst_vr = (int)typed_vr(&c->dst_type);
        } else if (!strcmp(buf, "visit") || !strcmp(buf, "init_visit")) {
            Exchange *x = buf[0] == 'i' ? &init_x : &step_x;
            int i = instance_index();
            x->vin = xrealloc(x->vin, sizeof *x->vin * (size_t)(x->n_visit + 1));
            x->vout = xrealloc(x->vout, sizeof *x->vout * (size_t)(x->n_visit + 1));
            read_vrs(&x->vin[x->n_visit], i);
            read_vrs(&x->vout[x->n_visit], i);
            x->n_visit++;
        } else if (!strcmp(buf, "late") || !strcmp(buf, "init_late")) {
            Exchange *x = buf[0] == 'i' ? &init_x : &step_x;
            int i = instance_index();
            Block *b = PUSH(x->late, x->n_late);
            read_vrs(b, i);
        } else if (!strcmp(buf, "peek")) {
            int i = instance_index();
            Block *b = PUSH(peek, n_peek);
            read_vrs(b, i);
        } else if (!strcmp(buf, "record")) {
            Record *r = PUSH(rec, n_rec);
            r->inst = instance_index(); r->vr = typed_vr(&r->type); r->name = token();
        } else {
            bad_wiring(buf);
        }
    }
    if (n_inst == 0 || h <= 0.0 || n_steps < 0) bad_wiring("no instances or no experiment");
}

/* The slot of instance i's output (type, vr) among the outputs the step's visits read, or -1. */
static int output_slot(int i, char type, unsigned vr) {
    for (int v = 0; v < step_x.n_visit; v++)
        if (step_x.vout[v].inst == i)
            for (int k = 0; k < step_x.vout[v].n; k++)
                if (step_x.vout[v].vr[k] == vr && step_x.vout[v].type[k] == type) return step_x.vout[v].slot[k];
    return -1;
}

/* The slot holding the source of instance i's input (type, vr). */
static int source_slot(int i, char type, unsigned vr) {
    for (int c = 0; c < n_con; c++)
        if (con[c].dst == i && (unsigned)con[c].dst_vr == vr && con[c].dst_type == type) {
            int s = output_slot(con[c].src, con[c].src_type, (unsigned)con[c].src_vr);
            if (s < 0) bad_wiring("a connection's source is not read by any visit");
            return s;
        }
    bad_wiring("an input to set is not connected");
    return -1;
}

static void resolve_inputs(Exchange *x) {
    for (int v = 0; v < x->n_visit; v++)
        for (int k = 0; k < x->vin[v].n; k++)
            x->vin[v].slot[k] = source_slot(x->vin[v].inst, x->vin[v].type[k], x->vin[v].vr[k]);
    for (int l = 0; l < x->n_late; l++)
        for (int k = 0; k < x->late[l].n; k++)
            x->late[l].slot[k] = source_slot(x->late[l].inst, x->late[l].type[k], x->late[l].vr[k]);
}

static void resolve(void) {
    for (int v = 0; v < step_x.n_visit; v++)       /* the step's outputs: consecutive slots */
        for (int k = 0; k < step_x.vout[v].n; k++) step_x.vout[v].slot[k] = n_values++;
    for (int v = 0; v < init_x.n_visit; v++)       /* the same outputs, grouped otherwise */
        for (int k = 0; k < init_x.vout[v].n; k++) {
            init_x.vout[v].slot[k] = output_slot(init_x.vout[v].inst, init_x.vout[v].type[k], init_x.vout[v].vr[k]);
            if (init_x.vout[v].slot[k] < 0) bad_wiring("an init_visit reads an output no visit reads");
        }
    resolve_inputs(&step_x);
    resolve_inputs(&init_x);
    for (int r = 0; r < n_rec; r++) {
        rec[r].slot = output_slot(rec[r].inst, rec[r].type, rec[r].vr);
        if (rec[r].slot < 0) {      /* a recorded input: its source's value, if connected */
            for (int c = 0; c < n_con; c++)
                if (con[c].dst == rec[r].inst && (unsigned)con[c].dst_vr == rec[r].vr && con[c].dst_type == rec[r].type)
                    rec[r].slot = source_slot(rec[r].inst, rec[r].type, rec[r].vr);
        }
    }
    values = xrealloc(NULL, sizeof *values * (size_t)(n_values + 1));
    memset(values, 0, sizeof *values * (size_t)(n_values + 1));
}

static void *symbol(Instance *x, const char *name) {
    void *f = dlsym(x->lib, name);
    if (!f) {
        fprintf(stderr, "fmi2_host: %s: no symbol %s in %s.so\n", x->name, name, x->model);
        exit(FAIL_SETUP);
    }
    return f;
}

static void load(Instance *x) {
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", x->dir, x->model);
    x->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!x->lib) {
        fprintf(stderr, "fmi2_host: %s: cannot load %s: %s\n", x->name, path, dlerror());
        exit(FAIL_SETUP);
    }
    x->api.instantiate = (fmi2InstantiateTYPE *)symbol(x, "fmi2Instantiate");
    x->api.setupExperiment = (fmi2SetupExperimentTYPE *)symbol(x, "fmi2SetupExperiment");
    x->api.enterInitializationMode = (fmi2EnterInitializationModeTYPE *)symbol(x, "fmi2EnterInitializationMode");
    x->api.exitInitializationMode = (fmi2ExitInitializationModeTYPE *)symbol(x, "fmi2ExitInitializationMode");
    x->api.setReal = (fmi2SetRealTYPE *)symbol(x, "fmi2SetReal");
    x->api.getReal = (fmi2GetRealTYPE *)symbol(x, "fmi2GetReal");
    x->api.setInteger = (fmi2SetIntegerTYPE *)symbol(x, "fmi2SetInteger");
    x->api.getInteger = (fmi2GetIntegerTYPE *)symbol(x, "fmi2GetInteger");
    x->api.setBoolean = (fmi2SetBooleanTYPE *)symbol(x, "fmi2SetBoolean");
    x->api.getBoolean = (fmi2GetBooleanTYPE *)symbol(x, "fmi2GetBoolean");
    x->api.setString = (fmi2SetStringTYPE *)symbol(x, "fmi2SetString");
    x->api.doStep = (fmi2DoStepTYPE *)symbol(x, "fmi2DoStep");
    x->api.terminate = (fmi2TerminateTYPE *)symbol(x, "fmi2Terminate");
    x->api.freeInstance = (fmi2FreeInstanceTYPE *)symbol(x, "fmi2FreeInstance");
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

/* 0 when the status allows going on, else the failure is reported and the instance marked. */
static int check(int i, fmi2Status s, const char *function, double t) {
    if (s == fmi2OK || s == fmi2Warning) return 0;
    fprintf(stderr, "fmi2_host: %s (FMU %s) failed at t = %.10g s: %s returned %s\n",
            inst[i].name, inst[i].model, t, function, status_name(s));
    inst[i].failed = 1;
    inst[i].broken = s >= fmi2Error;
    return 1;
}

/* One call per type present in the block (Real, Integer, Boolean): the values of that type
 * gathered from (set) or scattered to (get) b->buf, which holds every element as a double. */
static int typed_call(Block *b, double t, int set) {
    Instance *x = &inst[b->inst];
    for (const char *kind = "rib"; *kind; kind++) {
        int m = 0;
        for (int k = 0; k < b->n; k++)
            if (b->type[k] == *kind) {
                b->tvr[m] = b->vr[k];
                if (set) { b->rbuf[m] = b->buf[k]; b->ibuf[m] = (int)b->buf[k]; }
                m++;
            }
        if (m == 0) continue;
        fmi2Status s;
        const char *fn;
        size_t n = (size_t)m;
        if (*kind == 'r') {
            s = set ? x->api.setReal(x->c, b->tvr, n, b->rbuf) : x->api.getReal(x->c, b->tvr, n, b->rbuf);
            fn = set ? "fmi2SetReal" : "fmi2GetReal";
        } else if (*kind == 'i') {
            s = set ? x->api.setInteger(x->c, b->tvr, n, b->ibuf) : x->api.getInteger(x->c, b->tvr, n, b->ibuf);
            fn = set ? "fmi2SetInteger" : "fmi2GetInteger";
        } else {
            s = set ? x->api.setBoolean(x->c, b->tvr, n, b->ibuf) : x->api.getBoolean(x->c, b->tvr, n, b->ibuf);
            fn = set ? "fmi2SetBoolean" : "fmi2GetBoolean";
        }
        if (check(b->inst, s, fn, t)) return 1;
        if (!set)
            for (int k = 0, j = 0; k < b->n; k++)
                if (b->type[k] == *kind) {
                    b->buf[k] = *kind == 'r' ? b->rbuf[j] : *kind == 'i' ? (double)b->ibuf[j] : (b->ibuf[j] != 0);
                    j++;
                }
    }
    return 0;
}

static int set_inputs(Block *b, double t) {
    if (b->n == 0) return 0;
    for (int k = 0; k < b->n; k++) b->buf[k] = values[b->slot[k]];
    return typed_call(b, t, 1);
}

static int get_outputs(Block *b, double t) {
    if (b->n == 0) return 0;
    if (typed_call(b, t, 0)) return 1;
    for (int k = 0; k < b->n; k++) values[b->slot[k]] = b->buf[k];
    return 0;
}

/* Phase 1 and phase 2 of the master's step (the visits in order, then the late inputs). */
static int phase1(Exchange *x, double t) {
    for (int v = 0; v < x->n_visit; v++)
        if (set_inputs(&x->vin[v], t) || get_outputs(&x->vout[v], t)) return 1;
    return 0;
}

/* The outputs of the "peek" lines, read with the inputs the last step left (values dropped). */
static int peek_outputs(double t) {
    for (int b = 0; b < n_peek; b++)
        if (peek[b].n && typed_call(&peek[b], t, 0)) return 1;
    return 0;
}

static int phase2(Exchange *x, double t) {
    for (int l = 0; l < x->n_late; l++)
        if (set_inputs(&x->late[l], t)) return 1;
    return 0;
}

static int write_row(FILE *f, double t) {
    fprintf(f, "%.17g", t);
    for (int r = 0; r < n_rec; r++) {
        double v;
        if (rec[r].slot >= 0) {
            v = values[rec[r].slot];
        } else {                   /* an unconnected input: the FMU's own value */
            fmi2ValueReference vr = rec[r].vr, tvr;
            double got, scratch;
            int ibuf;
            Block one = {rec[r].inst, 1, &vr, &rec[r].type, NULL, &got, &tvr, &scratch, &ibuf};
            if (typed_call(&one, t, 0)) return 1;
            v = got;
        }
        fprintf(f, ",%.17g", v);
    }
    fputc('\n', f);
    return 0;
}

static FILE *open_csv(const char *path) {
    FILE *f = fopen(path, "w");
    if (!f) { perror(path); exit(FAIL_SETUP); }
    fputs("time", f);
    for (int r = 0; r < n_rec; r++) fprintf(f, ",%s", rec[r].name);
    fputc('\n', f);
    return f;
}

static int initialise(int i) {
    Instance *x = &inst[i];
    Api *a = &x->api;
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", x->dir);
    x->c = a->instantiate(x->name, fmi2CoSimulation, x->guid, uri, &callbacks, fmi2False, fmi2True);
    if (!x->c) {
        fprintf(stderr, "fmi2_host: %s (FMU %s): fmi2Instantiate failed\n", x->name, x->model);
        x->failed = 1;
        return 1;
    }
    if (check(i, a->setupExperiment(x->c, fmi2False, 0.0, t_start, fmi2True, t_stop), "fmi2SetupExperiment", t_start))
        return 1;
    if (check(i, a->enterInitializationMode(x->c), "fmi2EnterInitializationMode", t_start)) return 1;
    for (int p = 0; p < n_par; p++) {
        if (par[p].inst != i) continue;
        fmi2ValueReference vr = par[p].vr;
        fmi2Status s;
        const char *fn;
        switch (par[p].type) {
        case 'r': s = a->setReal(x->c, &vr, 1, &par[p].real); fn = "fmi2SetReal (parameter)"; break;
        case 'i': s = a->setInteger(x->c, &vr, 1, &par[p].integer); fn = "fmi2SetInteger (parameter)"; break;
        case 'b': { fmi2Boolean b = par[p].integer ? fmi2True : fmi2False;
                    s = a->setBoolean(x->c, &vr, 1, &b); fn = "fmi2SetBoolean (parameter)"; break; }
        default: { fmi2String str = par[p].string;
                   s = a->setString(x->c, &vr, 1, &str); fn = "fmi2SetString (parameter)"; break; }
        }
        if (check(i, s, fn, t_start)) return 1;
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 3 || argc > 4) {
        fprintf(stderr, "usage: %s WIRING OUT.csv [INIT.csv]\n", argv[0]);
        return FAIL_SETUP;
    }
    wiring_name = argv[1];
    wiring = fopen(argv[1], "r");
    if (!wiring) { perror(argv[1]); return FAIL_SETUP; }
    read_wiring();
    fclose(wiring);
    resolve();
    for (int i = 0; i < n_inst; i++) load(&inst[i]);
    FILE *out = open_csv(argv[2]);

    int failed = 0;
    for (int i = 0; i < n_inst && !failed; i++) failed = initialise(i);
    /* One exchange in Initialization Mode (the file's init_visit/init_late, else the step's):
     * every output the step reads is read, every connected input set. */
    Exchange *init_exchange = init_x.n_visit ? &init_x : &step_x;
    if (!failed) failed = phase1(init_exchange, t_start) || phase2(init_exchange, t_start);
    if (!failed && argc == 4) {
        FILE *init = open_csv(argv[3]);
        failed = write_row(init, t_start);
        fclose(init);
    }
    for (int i = 0; i < n_inst && !failed; i++)
        failed = check(i, inst[i].api.exitInitializationMode(inst[i].c), "fmi2ExitInitializationMode", t_start);

    long k = 0;
    for (; !failed; k++) {
        double t = t_start + (double)k * h;     /* t_k from the integer k */
        if ((failed = peek_outputs(t)) || (failed = phase1(&step_x, t)) || (failed = write_row(out, t))) break;
        if (k == n_steps) break;
        if ((failed = phase2(&step_x, t))) break;
        for (int i = 0; i < n_inst && !failed; i++)
            failed = check(i, inst[i].api.doStep(inst[i].c, t, h, fmi2True), "fmi2DoStep", t);
    }
    fclose(out);

    /* FMI2_HOST_EXIT=no-free skips fmi2FreeInstance, =no-terminate skips both calls: a host
       that exits with its instances still allocated. */
    const char *how = getenv("FMI2_HOST_EXIT");
    int skip_free = how && (!strcmp(how, "no-free") || !strcmp(how, "no-terminate"));
    int skip_terminate = how && !strcmp(how, "no-terminate");
    for (int i = 0; i < n_inst; i++) {
        Instance *x = &inst[i];
        if (!x->c) continue;
        if (!skip_terminate && !x->broken && x->api.terminate(x->c) > fmi2Warning) x->broken = 1;
        if (!skip_free) x->api.freeInstance(x->c);
    }
    if (failed) return FAIL_FMI;
    fprintf(stderr, "fmi2_host: %ld steps of %d instances done\n", n_steps, n_inst);
    return 0;
}
