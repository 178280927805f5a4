/* GearRig.fmu's binary: the rig (ServoMotor, PowderBrake, GearPair) as one FMI 2.0 co-simulation FMU.
 *
 * The three FMUs are unpacked inside this FMU's resources (resources/<component>/, each a whole FMU:
 * its own binaries, resources and model description); resources/rig.txt, written by cosim/rig_fmu.py
 * from GearRig.ssp, lists them, the values bound to their variables, the connections and this FMU's
 * outputs, and this GearRig's GUID. This binary loads each component's own binary (dlopen / LoadLibrary), instantiates it
 * with this FMU's callbacks (its log messages go to this FMU's logger, prefixed with the component's
 * name), and does what the project's master (cosim/master.py) does, in the same order:
 *
 * - at fmi2ExitInitializationMode: per component (stepping order) fmi2SetupExperiment(t0) and the
 *   bound values, then the values that follow from this FMU's parameters speed_rpm and load_Nm
 *   (gear.omega_in_start = speed_rpm 2 pi / 60, motor.speed_rpm, motor.tau_start_Nm = (load_Nm +
 *   drag) Z1/Z2, brake.torque_Nm, as cosim.ssp.default_rig_parameters computes them), every
 *   fmi2EnterInitializationMode, the connections propagated once per component, every
 *   fmi2ExitInitializationMode;
 * - per inner step k (t_k = t0 + k h, h the rig's step): per component, its inputs set from the newest
 *   values of their sources (Gauss-Seidel: a source stepped earlier in this step gives its new value),
 *   fmi2DoStep(t_k, h), its outputs read. A communication step H runs round(H / h) inner steps and must
 *   be a whole number of them (within 1e-9 relative), from the communication point reached.
 *
 * So on the same FMUs it gives the master's arrays (the FMUs do the arithmetic). A component's status
 * above fmi2Warning stops the step with fmi2Error, the message naming the component, the step and t.
 * No FMU state (canGetAndSetFMUstate false). */
#include <ctype.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
#define SUFFIX ".dll"
#define PLATFORM "win64"
#else
#include <dlfcn.h>
#define SUFFIX ".so"
#define PLATFORM "linux64"
#if defined(__linux__) && defined(__x86_64__)
/* libdl's first versions (glibc >= 2.34 moved them into libc under a new version): loads with glibc >= 2.14 */
__asm__(".symver dlopen,dlopen@GLIBC_2.2.5");
__asm__(".symver dlsym,dlsym@GLIBC_2.2.5");
#endif
#endif

#include "../src/fmi2_api.h"

#ifndef GEARTE_SOURCE_SHA256
#error GEARTE_SOURCE_SHA256 must be defined by the build (gearte_native/build.sh)
#endif

FMI2_EXPORT const char *gearte_native_source_sha256(void);
const char *gearte_native_source_sha256(void) { return GEARTE_SOURCE_SHA256; }

#define MAX_COMPONENTS 8
#define MAX_FETCH 64    /* outputs read from one component after its step */
#define MAX_ITEMS 512
#define TEXT_SIZE 4096
#define RESOURCES_SIZE 3072   /* the resources folder's path; TEXT_SIZE holds it plus a component's names */
#define GUID_SIZE 128

struct Rig;

typedef struct {
    struct Rig *rig;
    char name[64];
    char model[128];
    char guid[GUID_SIZE];
    void *lib;
    fmi2Component c;
    Instantiate_t instantiate;
    FreeInstance_t free_instance;
    SetupExperiment_t setup;
    Lifecycle_t enter_init, exit_init, terminate;
    SetReal_t set_real;
    SetInteger_t set_integer, set_boolean;
    SetString_t set_string;
    GetReal_t get_real;
    GetInteger_t get_integer;
    DoStep_t do_step;
    /* its FMU state functions (NULL where the binary has none: GearRig's then refuse) */
    GetFMUstate_t get_state;
    SetFMUstate_t set_state;
    GetFMUstate_t free_state;      /* (fmi2FreeFMUstate has fmi2GetFMUstate's signature) */
    SerializedFMUstateSize_t state_size;
    SerializeFMUstate_t serialize;
    DeSerializeFMUstate_t deserialize;
    fmi2CallbackFunctions callbacks;
    char inst[256];                /* its instance name and resources URI (fmi2Reset instantiates it anew) */
    char uri[TEXT_SIZE];
    /* after each step: Real outputs fetched into slots, Integer outputs into islots */
    size_t n_fetch, n_ifetch;
    fmi2ValueReference fetch_vr[MAX_FETCH], ifetch_vr[MAX_FETCH];
    size_t fetch_slot[MAX_FETCH], ifetch_slot[MAX_FETCH];
    double fetched[MAX_FETCH];
    int ifetched[MAX_FETCH];
} Comp;

typedef struct { int ci; char type; fmi2ValueReference vr; double real; int integer; char *text; } Bind;
typedef struct { int ci; fmi2ValueReference vr; int kind; } Derived;   /* kind: 0 rpm, 1 rad/s, 2 N.m, 3 start N.m */
typedef struct { int dst; fmi2ValueReference dst_vr; size_t slot; int src; fmi2ValueReference src_vr; } Conn;

enum { INSTANTIATED, INITIALISATION, STEPPING, FAILED, TERMINATED };
static const char *const STATE_NAMES[] = {"instantiated", "initialization", "stepping", "failed", "terminated"};

typedef struct Rig {
    char instance_name[128];
    char guid[GUID_SIZE];          /* this GearRig's GUID (rig.txt: it depends on the FMUs inside) */
    const fmi2CallbackFunctions *host;
    int logging_on;
    int state;
    int outputs_valid;             /* the outputs were read after fmi2ExitInitializationMode (kept after fmi2Terminate) */
    double h, t0;
    long k;                        /* inner steps done */
    double speed_rpm, load_Nm, speed_lo, speed_hi, load_lo, load_hi, ratio, drag_Nm;
    double speed0_rpm, load0_Nm, t00;   /* rig.txt's speed, load and start time (fmi2Reset) */
    int n_comps;
    Comp comps[MAX_COMPONENTS];
    int n_binds, n_derived, n_conns;
    Bind binds[MAX_ITEMS];
    Derived derived[16];
    Conn conns[64];
    size_t n_slots, n_islots;
    double slots[MAX_ITEMS];
    int islots[MAX_ITEMS];
    size_t n_out, n_iout;          /* own outputs: Real vr 2 + i -> slots[out_slot[i]]; Integer vr i */
    size_t out_slot[MAX_ITEMS], iout_slot[MAX_ITEMS];
    char comp_error[TEXT_SIZE];    /* the last error a component logged ("<component>: <message>") */
    char failure[TEXT_SIZE];       /* why the rig is in state FAILED (its first failure): later calls repeat it */
    struct RigState **states;      /* the FMU states this instance made and has not freed */
    size_t n_states, cap_states;
} Rig;

/* -------------------------------------------------------------------------------------- logging */

/* The logger's message is a printf format (hosts such as fmpy's logger proxy and libcosim format it
 * with the variadic arguments, here none): a '%' of a text (a path, a percent-encoded URI, a
 * component's message) becomes '?', as the components' own messages do (src/fmu.c), so that no
 * conversion is left for the host to read arguments that are not there. */
static void rig_log(Rig *r, fmi2Status status, const char *category, const char *fmt, ...) {
    char msg[TEXT_SIZE], *p;
    va_list ap;
    if (!r || !r->host || !r->host->logger) return;
    if (!r->logging_on && status < fmi2Warning) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    for (p = msg; *p; p++)
        if (*p == '%') *p = '?';
    r->host->logger(r->host->componentEnvironment, r->instance_name, status, category, msg);
}

/* a component's log message, to the host's logger as "<component>: <message>" */
static void comp_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...) {
    Comp *c = (Comp *)env;
    char text[TEXT_SIZE];
    va_list ap;
    (void)name;
    if (!c || !c->rig) return;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    if (status >= fmi2Error)   /* (kept for the rig's failure reason, logged or not) */
        snprintf(c->rig->comp_error, sizeof c->rig->comp_error, "%.200s: %.3800s", c->name, text);
    rig_log(c->rig, status, category ? category : "", "%s: %s", c->name, text);
}

/* The rig fails (state FAILED): the message logged as an error and kept, with the last error a component
 * logged, as the reason the later calls repeat; the first failure's reason stays until fmi2Reset. */
static void rig_fail(Rig *r, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static void rig_fail(Rig *r, const char *fmt, ...) {
    char msg[TEXT_SIZE];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    rig_log(r, fmi2Error, "logStatusError", "%s", msg);
    if (r->state != FAILED || !r->failure[0])
        snprintf(r->failure, sizeof r->failure, "%.1500s%s%.2500s", msg, r->comp_error[0] ? "; " : "", r->comp_error);
    r->state = FAILED;
}

/* ------------------------------------------------------------------------------ loading components */

static void *load(const char *path) {
#if defined(_WIN32)
    return (void *)LoadLibraryA(path);
#else
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
}

static function_t symbol(void *lib, const char *name) {
    function_t f;
#if defined(_WIN32)
    FARPROC p = GetProcAddress((HMODULE)lib, name);
#else
    void *p = dlsym(lib, name);
#endif
    memcpy(&f, &p, sizeof f);
    return f;
}

#define BIND(field, fn)                                                                      \
    do {                                                                                           \
        function_t f_ = symbol(c->lib, fn);                                                        \
        if (!f_) { rig_log(r, fmi2Error, "logStatusError", "%s: %s has no %s", c->name, path, fn);   \
                   return 0; }                                                                     \
        memcpy(&c->field, &f_, sizeof f_);                                                         \
    } while (0)

static int load_component(Rig *r, Comp *c, const char *resources) {
    char path[TEXT_SIZE];
    snprintf(path, sizeof path, "%s/%s/binaries/" PLATFORM "/%s" SUFFIX, resources, c->name, c->model);
    c->lib = load(path);
    if (!c->lib) {
        rig_log(r, fmi2Error, "logStatusError", "%s: cannot load %s", c->name, path);
        return 0;
    }
    BIND(instantiate, "fmi2Instantiate");
    BIND(free_instance, "fmi2FreeInstance");
    BIND(setup, "fmi2SetupExperiment");
    BIND(enter_init, "fmi2EnterInitializationMode");
    BIND(exit_init, "fmi2ExitInitializationMode");
    BIND(terminate, "fmi2Terminate");
    BIND(set_real, "fmi2SetReal");
    BIND(set_integer, "fmi2SetInteger");
    BIND(set_boolean, "fmi2SetBoolean");
    BIND(set_string, "fmi2SetString");
    BIND(get_real, "fmi2GetReal");
    BIND(get_integer, "fmi2GetInteger");
    BIND(do_step, "fmi2DoStep");
#define BIND_OPTIONAL(field, fn)                                                                   \
    do {                                                                                           \
        function_t f_ = symbol(c->lib, fn);                                                        \
        if (f_) memcpy(&c->field, &f_, sizeof f_);                                                 \
    } while (0)
    BIND_OPTIONAL(get_state, "fmi2GetFMUstate");
    BIND_OPTIONAL(set_state, "fmi2SetFMUstate");
    BIND_OPTIONAL(free_state, "fmi2FreeFMUstate");
    BIND_OPTIONAL(state_size, "fmi2SerializedFMUstateSize");
    BIND_OPTIONAL(serialize, "fmi2SerializeFMUstate");
    BIND_OPTIONAL(deserialize, "fmi2DeSerializeFMUstate");
#undef BIND_OPTIONAL
    return 1;
}

/* "file:///a/b%20c/" -> "/a/b c" (no trailing slash); 0 if not a file URI */
static int uri_to_path(const char *uri, char *out, size_t size) {
    const char *p = uri;
    size_t n = 0;
    if (!uri || strncmp(p, "file:", 5) != 0) return 0;
    p += 5;
    if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//", 2) == 0) return 0;        /* another host */
#if defined(_WIN32)
    if (p[0] == '/' && p[1] && p[2] == ':') p++;        /* file:///C:/x */
#endif
    while (*p && n + 1 < size) {
        if (p[0] == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2]) &&
            !(p[1] == '0' && p[2] == '0')) {
            char hex[3] = {p[1], p[2], 0};
            out[n++] = (char)strtol(hex, NULL, 16);
            p += 3;
        } else {
            out[n++] = *p++;
        }
    }
    while (n > 0 && (out[n - 1] == '/' || out[n - 1] == '\\')) n--;
    out[n] = 0;
    return n > 0;
}

/* "file://" + path percent-encoded (every byte outside A-Z a-z 0-9 - . _ ~ /; Windows: \ as /), as an
 * FMU's fmuResourceLocation (tail appended, encoded likewise); 0 if it does not fit */
static int path_to_uri(const char *path, const char *tail, char *out, size_t size) {
    static const char hex[] = "0123456789ABCDEF";
    size_t n = 0;
    const char *parts[2];
    int i;
    parts[0] = path;
    parts[1] = tail;
    if (size < 9) return 0;
    memcpy(out, path[0] == '/' ? "file://" : "file:///", path[0] == '/' ? 7 : 8);
    n = path[0] == '/' ? 7 : 8;
    for (i = 0; i < 2; i++) {
        const unsigned char *p = (const unsigned char *)parts[i];
        for (; *p; p++) {
            int plain = (*p >= 'A' && *p <= 'Z') || (*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9') ||
                        *p == '-' || *p == '.' || *p == '_' || *p == '~' || *p == '/';
#if defined(_WIN32)
            if (*p == '\\') { if (n + 1 >= size) return 0; out[n++] = '/'; continue; }
#endif
            if (plain) {
                if (n + 1 >= size) return 0;
                out[n++] = (char)*p;
            } else {
                if (n + 3 >= size) return 0;
                out[n++] = '%';
                out[n++] = hex[*p >> 4];
                out[n++] = hex[*p & 15];
            }
        }
    }
    out[n] = 0;
    return 1;
}

/* --------------------------------------------------------------------------------- configuration */

/* the slot holding output vr of component ci (a new one if needed); (size_t)-1 when full */
static size_t slot_of(Rig *r, int ci, fmi2ValueReference vr, int integer) {
    Comp *c = &r->comps[ci];
    size_t i;
    if (integer) {
        for (i = 0; i < c->n_ifetch; i++)
            if (c->ifetch_vr[i] == vr) return c->ifetch_slot[i];
        if (c->n_ifetch >= MAX_FETCH || r->n_islots >= MAX_ITEMS) return (size_t)-1;
        c->ifetch_vr[c->n_ifetch] = vr;
        c->ifetch_slot[c->n_ifetch] = r->n_islots;
        c->n_ifetch++;
        return r->n_islots++;
    }
    for (i = 0; i < c->n_fetch; i++)
        if (c->fetch_vr[i] == vr) return c->fetch_slot[i];
    if (c->n_fetch >= MAX_FETCH || r->n_slots >= MAX_ITEMS) return (size_t)-1;
    c->fetch_vr[c->n_fetch] = vr;
    c->fetch_slot[c->n_fetch] = r->n_slots;
    c->n_fetch++;
    return r->n_slots++;
}

static int read_config(Rig *r, const char *resources) {
    char path[TEXT_SIZE], line[TEXT_SIZE], word[64];
    FILE *f;
    int ok = 1, lineno = 0;
    snprintf(path, sizeof path, "%s/rig.txt", resources);
    f = fopen(path, "r");
    if (!f) {
        rig_log(r, fmi2Error, "logStatusError", "cannot read %s", path);
        return 0;
    }
    while (ok && fgets(line, sizeof line, f)) {
        int ci, n = 0;
        unsigned vr, vr2;
        char type, kind[16];
        size_t len = strlen(line);
        lineno++;
        while (len > 0 && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = 0;
        if (len == 0 || line[0] == '#') continue;
        if (sscanf(line, "%63s%n", word, &n) != 1) continue;
        if (!strcmp(word, "guid")) ok = sscanf(line + n, "%127s", r->guid) == 1;
        else if (!strcmp(word, "step_s")) ok = sscanf(line + n, "%lf", &r->h) == 1 && r->h > 0 && isfinite(r->h);
        else if (!strcmp(word, "start_s")) ok = sscanf(line + n, "%lf", &r->t0) == 1;
        else if (!strcmp(word, "speed_rpm")) ok = sscanf(line + n, "%lf %lf %lf", &r->speed_rpm, &r->speed_lo,
                                                         &r->speed_hi) == 3;
        else if (!strcmp(word, "load_Nm")) ok = sscanf(line + n, "%lf %lf %lf", &r->load_Nm, &r->load_lo,
                                                       &r->load_hi) == 3;
        else if (!strcmp(word, "ratio")) ok = sscanf(line + n, "%lf", &r->ratio) == 1;
        else if (!strcmp(word, "drag_Nm")) ok = sscanf(line + n, "%lf", &r->drag_Nm) == 1;
        else if (!strcmp(word, "component")) {
            Comp *c = &r->comps[r->n_comps];
            ok = r->n_comps < MAX_COMPONENTS &&
                 sscanf(line + n, "%63s %127s %127s", c->name, c->model, c->guid) == 3;
            if (ok) { c->rig = r; r->n_comps++; }
        } else if (!strcmp(word, "bind")) {
            Bind *b = &r->binds[r->n_binds];
            int m = 0;
            ok = r->n_binds < MAX_ITEMS && sscanf(line + n, "%d %c %u %n", &ci, &type, &vr, &m) == 3 &&
                 ci >= 0 && ci < r->n_comps;
            if (ok) {
                const char *v = line + n + m;
                b->ci = ci; b->type = type; b->vr = vr; b->text = NULL;
                if (type == 'R') ok = sscanf(v, "%lf", &b->real) == 1;
                else if (type == 'I' || type == 'B') ok = sscanf(v, "%d", &b->integer) == 1;
                else if (type == 'S') {
                    b->text = (char *)malloc(strlen(v) + 1);
                    ok = b->text != NULL;
                    if (ok) strcpy(b->text, v);
                } else ok = 0;
                if (ok) r->n_binds++;
            }
        } else if (!strcmp(word, "derived")) {
            Derived *d = &r->derived[r->n_derived];
            ok = r->n_derived < 16 && sscanf(line + n, "%d %u %15s", &ci, &vr, kind) == 3 && ci >= 0 &&
                 ci < r->n_comps;
            if (ok) {
                d->ci = ci; d->vr = vr;
                d->kind = !strcmp(kind, "rpm") ? 0 : !strcmp(kind, "rad_s") ? 1 : !strcmp(kind, "Nm") ? 2
                        : !strcmp(kind, "start_Nm") ? 3 : -1;
                ok = d->kind >= 0;
                if (ok) r->n_derived++;
            }
        } else if (!strcmp(word, "connect")) {
            int src;
            Conn *cn = &r->conns[r->n_conns];
            ok = r->n_conns < 64 && sscanf(line + n, "%d %u %d %u", &ci, &vr, &src, &vr2) == 4 && ci >= 0 &&
                 ci < r->n_comps && src >= 0 && src < r->n_comps;
            if (ok) {
                cn->dst = ci; cn->dst_vr = vr; cn->src = src; cn->src_vr = vr2;
                cn->slot = slot_of(r, src, vr2, 0);
                ok = cn->slot != (size_t)-1;
                if (ok) r->n_conns++;
            }
        } else if (!strcmp(word, "output")) {
            ok = sscanf(line + n, " %c %d %u", &type, &ci, &vr) == 3 && ci >= 0 && ci < r->n_comps &&
                 (type == 'R' || type == 'I');
            if (ok) {
                const size_t slot = slot_of(r, ci, vr, type == 'I');
                ok = slot != (size_t)-1 && (type == 'R' ? r->n_out : r->n_iout) < MAX_ITEMS;
                if (ok && type == 'R') r->out_slot[r->n_out++] = slot;
                else if (ok) r->iout_slot[r->n_iout++] = slot;
            }
        } else ok = 0;
    }
    fclose(f);
    if (!ok) rig_log(r, fmi2Error, "logStatusError", "%s, line %d: not understood", path, lineno);
    else if (r->n_comps < 1 || !(r->h > 0)) {
        rig_log(r, fmi2Error, "logStatusError", "%s names no component or no step", path);
        ok = 0;
    }
    return ok;
}

/* ------------------------------------------------------------------------------------ lifecycle */

/* A call in a state where FMI 2.0 does not allow it: refused with fmi2Error and one message. */
static fmi2Status sequence_error(Rig *r, const char *call, const char *allowed) {
    rig_log(r, fmi2Error, "logStatusError", "%s called in state '%s': refused (allowed %s; FMI 2.0 calling "
            "sequence)", call, STATE_NAMES[r->state], allowed);
    return fmi2Error;
}

static void drop_states(Rig *r);

static void free_rig(Rig *r) {
    int i;
    drop_states(r);
    free(r->states);
    for (i = r->n_comps - 1; i >= 0; i--) {
        Comp *c = &r->comps[i];
        if (c->c && c->free_instance) c->free_instance(c->c);
        c->c = NULL;
        /* the libraries stay loaded: a component's binary may keep threads or atexit handlers */
    }
    for (i = 0; i < r->n_binds; i++) free(r->binds[i].text);
    free(r);
}

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                                          const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                          fmi2Boolean logging_on) {
    char resources[RESOURCES_SIZE], uri[TEXT_SIZE];
    Rig *r;
    int i;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    r = (Rig *)calloc(1, sizeof *r);
    if (!r) return NULL;
    snprintf(r->instance_name, sizeof r->instance_name, "%s", name ? name : "");
    r->host = functions;
    r->logging_on = logging_on != 0;
    if (type != fmi2CoSimulation) {
        rig_log(r, fmi2Error, "logStatusError", "GearRig is a co-simulation FMU only");
        free(r);
        return NULL;
    }
    if (!uri_to_path(location, resources, sizeof resources)) {
        rig_log(r, fmi2Error, "logStatusError", "fmuResourceLocation must be a file URI, got %s",
                location ? location : "(null)");
        free(r);
        return NULL;
    }
    if (!read_config(r, resources)) {
        free_rig(r);
        return NULL;
    }
    r->speed0_rpm = r->speed_rpm;
    r->load0_Nm = r->load_Nm;
    r->t00 = r->t0;
    if (!guid || strcmp(guid, r->guid) != 0) {
        rig_log(r, fmi2Error, "logStatusError", "wrong GUID %s (this GearRig is %s)", guid ? guid : "(null)",
                r->guid);
        free_rig(r);
        return NULL;
    }
    for (i = 0; i < r->n_comps; i++) {
        Comp *c = &r->comps[i];
        fmi2CallbackFunctions cb = {comp_logger, functions->allocateMemory, functions->freeMemory, NULL, c};
        char inst[256];
        memcpy(&c->callbacks, &cb, sizeof cb);
        if (!load_component(r, c, resources)) {
            free_rig(r);
            return NULL;
        }
        snprintf(inst, sizeof inst, "/%s/resources", c->name);
        if (!path_to_uri(resources, inst, uri, sizeof uri)) {
            rig_log(r, fmi2Error, "logStatusError", "%s: the resource path is too long", c->name);
            free_rig(r);
            return NULL;
        }
        snprintf(inst, sizeof inst, "%s.%s", r->instance_name, c->name);   /* (a local: no overlap with *r) */
        memcpy(c->inst, inst, sizeof c->inst);
        memcpy(c->uri, uri, sizeof c->uri);
        c->c = c->instantiate(c->inst, fmi2CoSimulation, c->guid, c->uri, &c->callbacks, fmi2False, logging_on);
        if (!c->c) {
            rig_log(r, fmi2Error, "logStatusError", "%s (%s): fmi2Instantiate failed", c->name, c->model);
            free_rig(r);
            return NULL;
        }
    }
    r->state = INSTANTIATED;
    return r;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {
    if (c) free_rig((Rig *)c);
}

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    if (!c) return fmi2Error;
    if (n > 0 && !cat) {
        rig_log((Rig *)c, fmi2Error, "logStatusError", "fmi2SetDebugLogging: categories must not be NULL when "
                "nCategories = %lu", (unsigned long)n);
        return fmi2Error;
    }
    ((Rig *)c)->logging_on = on != 0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                                           fmi2Boolean stop_defined, fmi2Real stop) {
    Rig *r = (Rig *)c;
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    if (!r) return fmi2Error;
    if (r->state != INSTANTIATED) return sequence_error(r, "fmi2SetupExperiment", "after fmi2Instantiate only");
    if (!isfinite(start)) {
        rig_log(r, fmi2Error, "logStatusError", "startTime must be finite, got %g", start);
        return fmi2Error;
    }
    r->t0 = start;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Rig *r = (Rig *)c;
    if (!r) return fmi2Error;
    if (r->state != INSTANTIATED)
        return sequence_error(r, "fmi2EnterInitializationMode", "after fmi2Instantiate only");
    r->state = INITIALISATION;
    return fmi2OK;
}

static int checked(Rig *r, Comp *c, const char *what, fmi2Status s) {
    if (s > fmi2Warning) {
        rig_fail(r, "%s (%s): %s returned status %d", c->name, c->model, what, (int)s);
        return 0;
    }
    return 1;
}

static int fetch(Rig *r, Comp *c) {
    size_t i;
    int s = 0;
    if (c->n_fetch) {
        s |= c->get_real(c->c, c->fetch_vr, c->n_fetch, c->fetched);
        for (i = 0; i < c->n_fetch; i++) r->slots[c->fetch_slot[i]] = c->fetched[i];
    }
    if (c->n_ifetch) {
        s |= c->get_integer(c->c, c->ifetch_vr, c->n_ifetch, c->ifetched);
        for (i = 0; i < c->n_ifetch; i++) r->islots[c->ifetch_slot[i]] = c->ifetched[i];
    }
    return s;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Rig *r = (Rig *)c;
    int i, j, pass;
    if (!r) return fmi2Error;
    if (r->state != INITIALISATION)
        return sequence_error(r, "fmi2ExitInitializationMode", "after fmi2EnterInitializationMode only");
    r->comp_error[0] = '\0';
    if (!(r->speed_rpm >= r->speed_lo && r->speed_rpm <= r->speed_hi) || !(r->speed_rpm > 0)) {
        rig_fail(r, "parameter speed_rpm must be in (%.10g, %.10g] rpm, got %.17g", r->speed_lo, r->speed_hi,
                 r->speed_rpm);
        return fmi2Error;
    }
    if (!(r->load_Nm >= r->load_lo && r->load_Nm <= r->load_hi)) {
        rig_fail(r, "parameter load_Nm must be in [%.10g, %.10g] N.m, got %.17g", r->load_lo, r->load_hi,
                 r->load_Nm);
        return fmi2Error;
    }
    for (i = 0; i < r->n_comps; i++) {
        Comp *cp = &r->comps[i];
        if (!checked(r, cp, "fmi2SetupExperiment", cp->setup(cp->c, fmi2False, 0.0, r->t0, fmi2False, 0.0)))
            return fmi2Error;
        for (j = 0; j < r->n_binds; j++) {
            Bind *b = &r->binds[j];
            fmi2Status s;
            if (b->ci != i) continue;
            if (b->type == 'R') s = cp->set_real(cp->c, &b->vr, 1, &b->real);
            else if (b->type == 'I') s = cp->set_integer(cp->c, &b->vr, 1, &b->integer);
            else if (b->type == 'B') s = cp->set_boolean(cp->c, &b->vr, 1, &b->integer);
            else { fmi2String t = b->text; s = cp->set_string(cp->c, &b->vr, 1, &t); }
            if (!checked(r, cp, "setting a bound value", s)) return fmi2Error;
        }
        for (j = 0; j < r->n_derived; j++) {
            Derived *d = &r->derived[j];
            double v;
            if (d->ci != i) continue;
            /* cosim.ssp.default_rig_parameters, operation for operation */
            if (d->kind == 0) v = r->speed_rpm;
            else if (d->kind == 1) v = r->speed_rpm * 2.0 * 3.141592653589793 / 60.0;
            else if (d->kind == 2) v = r->load_Nm;
            else v = (r->load_Nm + r->drag_Nm) * r->ratio;
            if (!checked(r, cp, "setting the speed or load", cp->set_real(cp->c, &d->vr, 1, &v))) return fmi2Error;
        }
    }
    for (i = 0; i < r->n_comps; i++)
        if (!checked(r, &r->comps[i], "fmi2EnterInitializationMode", r->comps[i].enter_init(r->comps[i].c)))
            return fmi2Error;
    for (pass = 0; pass < r->n_comps; pass++) {
        for (i = 0; i < r->n_comps; i++) {
            for (j = 0; j < r->n_conns; j++) {
                Conn *cn = &r->conns[j];
                double v;
                if (cn->dst != i) continue;
                if (!checked(r, &r->comps[cn->src], "fmi2GetReal",
                             r->comps[cn->src].get_real(r->comps[cn->src].c, &cn->src_vr, 1, &v)) ||
                    !checked(r, &r->comps[i], "fmi2SetReal", r->comps[i].set_real(r->comps[i].c, &cn->dst_vr, 1, &v)))
                    return fmi2Error;
            }
        }
    }
    for (i = 0; i < r->n_comps; i++)
        if (!checked(r, &r->comps[i], "fmi2ExitInitializationMode", r->comps[i].exit_init(r->comps[i].c)))
            return fmi2Error;
    for (i = 0; i < r->n_comps; i++)
        if (!checked(r, &r->comps[i], "reading outputs", (fmi2Status)fetch(r, &r->comps[i]))) return fmi2Error;
    r->k = 0;
    r->state = STEPPING;
    r->outputs_valid = 1;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean no_prior) {
    Rig *r = (Rig *)c;
    double n_real, t_reached;
    long n, j;
    int i;
    size_t m;
    (void)no_prior;
    if (!r) return fmi2Error;
    if (r->state != STEPPING) {
        if (r->state == FAILED)
            rig_log(r, fmi2Error, "logStatusError", "fmi2DoStep refused: an earlier call failed (%s); reset the "
                    "rig (fmi2Reset)", r->failure[0] ? r->failure : "no reason kept");
        else
            rig_log(r, fmi2Error, "logStatusError", "fmi2DoStep called %s", r->state == TERMINATED
                    ? "after fmi2Terminate" : "before fmi2ExitInitializationMode");
        return fmi2Error;
    }
    r->comp_error[0] = '\0';   /* (a component's earlier refusal is no reason for this step's failure) */
    n_real = H / r->h;
    t_reached = r->t0 + (double)r->k * r->h;
    /* n_real checked before its conversion to long (a NaN or one beyond LONG_MAX has none) */
    n = (H > 0 && n_real >= 0.5 && n_real < 1e15) ? (long)floor(n_real + 0.5) : 0;
    if (n < 1 || fabs(n_real - (double)n) > 1e-9 * n_real) {
        rig_log(r, fmi2Error, "logStatusError", "communication step %.10g s must be a whole number (>= 1) of the "
                "rig's step %.10g s", H, r->h);
        return fmi2Error;
    }
    if (!(fabs(t - t_reached) <= 1e-9 * (fabs(t_reached) + r->h))) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2DoStep from t = %.10g s, the rig is at t = %.10g s", t,
                t_reached);
        return fmi2Error;
    }
    for (j = 0; j < n; j++) {
        const double tk = r->t0 + (double)r->k * r->h;
        for (i = 0; i < r->n_comps; i++) {
            Comp *cp = &r->comps[i];
            int s = 0;
            for (m = 0; m < (size_t)r->n_conns; m++) {
                Conn *cn = &r->conns[m];
                if (cn->dst == i) s |= cp->set_real(cp->c, &cn->dst_vr, 1, &r->slots[cn->slot]);
            }
            s |= cp->do_step(cp->c, tk, r->h, fmi2True);
            s |= fetch(r, cp);
            if (s > fmi2Warning) {
                rig_fail(r, "%s (%s) returned status %d in the step from t = %.6g s (step %ld, h = %g s)", cp->name,
                         cp->model, s, tk, r->k, r->h);
                return fmi2Error;
            }
        }
        r->k++;
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------- variables */

#define VR_SPEED 0
#define VR_LOAD 1
#define VR_FIRST_OUTPUT 2

/* FMI 2.0: vr and value are arrays of nvr elements; NULL with nvr > 0 is refused (1), never read */
static int arrays_missing(Rig *r, const char *fname, const void *vr, const void *v, size_t n) {
    if (n == 0 || (vr && v)) return 0;
    rig_log(r, fmi2Error, "logStatusError", "%s: argument %s must not be NULL when nvr = %lu", fname,
            !vr ? "vr" : "value", (unsigned long)n);
    return 1;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Rig *r = (Rig *)c;
    size_t i;
    if (!r) return fmi2Error;
    if (arrays_missing(r, "fmi2SetReal", vr, v, n)) return fmi2Error;
    for (i = 0; i < n; i++) {   /* every value checked first: a refused call changes nothing */
        if (vr[i] != VR_SPEED && vr[i] != VR_LOAD) {
            rig_log(r, fmi2Error, "logStatusError", "fmi2SetReal: value reference %u is not a parameter (speed_rpm "
                    "is 0, load_Nm 1)", vr[i]);
            return fmi2Error;
        }
        if (r->state != INSTANTIATED && r->state != INITIALISATION) {
            rig_log(r, fmi2Error, "logStatusError", "fmi2SetReal: %s is a fixed parameter, set before "
                    "fmi2ExitInitializationMode", vr[i] == VR_SPEED ? "speed_rpm" : "load_Nm");
            return fmi2Error;
        }
        if (!isfinite(v[i])) {
            rig_log(r, fmi2Error, "logStatusError", "parameter %s must be finite, got %g",
                    vr[i] == VR_SPEED ? "speed_rpm" : "load_Nm", v[i]);
            return fmi2Error;
        }
    }
    for (i = 0; i < n; i++) {
        if (vr[i] == VR_SPEED) r->speed_rpm = v[i];
        else r->load_Nm = v[i];
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Rig *r = (Rig *)c;
    size_t i;
    if (!r) return fmi2Error;
    if (arrays_missing(r, "fmi2GetReal", vr, v, n)) return fmi2Error;
    for (i = 0; i < n; i++) {
        if (vr[i] == VR_SPEED) v[i] = r->speed_rpm;
        else if (vr[i] == VR_LOAD) v[i] = r->load_Nm;
        else if (vr[i] >= VR_FIRST_OUTPUT && vr[i] - VR_FIRST_OUTPUT < r->n_out)
            v[i] = r->outputs_valid ? r->slots[r->out_slot[vr[i] - VR_FIRST_OUTPUT]] : 0.0;
        else {
            rig_log(r, fmi2Error, "logStatusError", "fmi2GetReal: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Rig *r = (Rig *)c;
    size_t i;
    if (!r) return fmi2Error;
    if (arrays_missing(r, "fmi2GetInteger", vr, v, n)) return fmi2Error;
    for (i = 0; i < n; i++) {
        if (vr[i] >= r->n_iout) {
            rig_log(r, fmi2Error, "logStatusError", "fmi2GetInteger: unknown value reference %u", vr[i]);
            return fmi2Error;
        }
        v[i] = r->outputs_valid ? r->islots[r->iout_slot[vr[i]]] : 0;
    }
    return fmi2OK;
}

static fmi2Status no_such(fmi2Component c, const char *what, size_t n) {
    if (n == 0) return fmi2OK;
    rig_log((Rig *)c, fmi2Error, "logStatusError", "%s: GearRig has no such variable", what);
    return fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)vr; (void)v;
    return no_such(c, "fmi2GetBoolean", n);
}
FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)vr; (void)v;
    return no_such(c, "fmi2GetString", n);
}
FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)vr; (void)v;
    return no_such(c, "fmi2SetInteger (the Integer variables are outputs)", n);
}
FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)vr; (void)v;
    return no_such(c, "fmi2SetBoolean", n);
}
FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)vr; (void)v;
    return no_such(c, "fmi2SetString", n);
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    Rig *r = (Rig *)c;
    int i;
    fmi2Status worst = fmi2OK;
    if (!r) return fmi2Error;
    if (r->state == STEPPING || r->state == FAILED)
        for (i = 0; i < r->n_comps; i++) {
            fmi2Status s = r->comps[i].c ? r->comps[i].terminate(r->comps[i].c) : fmi2Error;
            if (s > worst) worst = s;
        }
    r->state = TERMINATED;
    return worst > fmi2Warning ? fmi2Error : fmi2OK;
}

/* As if fmi2Instantiate had been called (FMI 2.0): every component instantiated anew, whatever its own
 * fmi2Reset does (a pythonfmu build keeps no such promise), the parameters and the start time back to
 * rig.txt's, no step done, no output read. */
FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    Rig *r = (Rig *)c;
    int i;
    if (!r) return fmi2Error;
    drop_states(r);   /* (the components' states go with their instances) */
    for (i = r->n_comps - 1; i >= 0; i--) {
        Comp *cp = &r->comps[i];
        if (cp->c) cp->free_instance(cp->c);
        cp->c = NULL;
    }
    r->state = FAILED;
    r->failure[0] = r->comp_error[0] = '\0';
    for (i = 0; i < r->n_comps; i++) {
        Comp *cp = &r->comps[i];
        cp->c = cp->instantiate(cp->inst, fmi2CoSimulation, cp->guid, cp->uri, &cp->callbacks, fmi2False,
                                r->logging_on);
        if (!cp->c) {
            rig_fail(r, "fmi2Reset: %s (%s): fmi2Instantiate failed", cp->name, cp->model);
            return fmi2Error;
        }
    }
    r->speed_rpm = r->speed0_rpm;
    r->load_Nm = r->load0_Nm;
    r->t0 = r->t00;
    r->k = 0;
    r->outputs_valid = 0;
    memset(r->slots, 0, sizeof r->slots);
    memset(r->islots, 0, sizeof r->islots);
    r->state = INSTANTIATED;
    return fmi2OK;
}

static fmi2Status unsupported(fmi2Component c, const char *what) {
    rig_log((Rig *)c, fmi2Error, "logStatusError", "%s is not supported by GearRig", what);
    return fmi2Error;
}

/* ------------------------------------------------------------------------------------- FMU state */

/* GearRig's FMU state: its own (lifecycle, inner steps done, start time, speed, load, the coupling's
 * slots, the failure's reason) and one FMU state per component, which each component takes, restores,
 * serializes and checks itself. A state belongs to the instance that made it (another instance takes
 * it serialized) and lives until fmi2FreeFMUstate, fmi2Reset or fmi2FreeInstance (the last two free
 * the components' states with the components' instances). The serialized form: the header
 * "GEARTE-RIGSTATE/1 <GUID>\n", the rig's fields little-endian (uint32 for the flags, counts and
 * sizes, IEEE 754 binary64 for the numbers, two's complement int32 for the Integer slots, the reason's
 * bytes), then per component (rig.txt's order) its serialized state's size and bytes. */
#define RIG_STATE_MAGIC 0x52494753u /* "RIGS" */
#define RIG_STATE_HEADER "GEARTE-RIGSTATE/1 "
#define MAX_INNER_STEPS 1e15        /* k's bound: (double)k exact, t0 + k h meaningful */

typedef struct RigState {
    unsigned magic;
    int complete;                  /* 0: an fmi2GetFMUstate into it failed part way (refused by set) */
    int state, outputs_valid;
    long k;
    double t0, speed_rpm, load_Nm;
    double slots[MAX_ITEMS];
    int islots[MAX_ITEMS];
    char failure[TEXT_SIZE];
    fmi2FMUstate comp[MAX_COMPONENTS];
} RigState;

static int owns(const Rig *r, const void *s) {
    size_t i;
    for (i = 0; s && i < r->n_states; i++)
        if (r->states[i] == s) return 1;
    return 0;
}

static int remember(Rig *r, RigState *s) {
    if (r->n_states == r->cap_states) {
        size_t cap = r->cap_states ? 2 * r->cap_states : 8;
        RigState **p = (RigState **)realloc(r->states, cap * sizeof *p);
        if (!p) return 0;
        r->states = p;
        r->cap_states = cap;
    }
    r->states[r->n_states++] = s;
    return 1;
}

static void forget(Rig *r, const RigState *s) {
    size_t i;
    for (i = 0; i < r->n_states; i++)
        if (r->states[i] == s) {
            r->states[i] = r->states[--r->n_states];
            return;
        }
}

/* the components' states freed by the components, then the state itself */
static void release_state(Rig *r, RigState *s) {
    int i;
    for (i = 0; i < r->n_comps; i++) {
        Comp *cp = &r->comps[i];
        if (s->comp[i] && cp->c && cp->free_state) cp->free_state(cp->c, &s->comp[i]);
        s->comp[i] = NULL;
    }
    s->magic = 0;
    free(s);
}

static void drop_states(Rig *r) {
    size_t i;
    for (i = 0; i < r->n_states; i++) release_state(r, r->states[i]);
    r->n_states = 0;
}

/* the first component without the FMU state functions, as "<name> (<model>) has no <function>"; 0 if none */
static int states_missing(const Rig *r, char *why, size_t n) {
    int i;
    for (i = 0; i < r->n_comps; i++) {
        const Comp *cp = &r->comps[i];
        const char *fn = !cp->get_state ? "fmi2GetFMUstate" : !cp->set_state ? "fmi2SetFMUstate"
                         : !cp->free_state ? "fmi2FreeFMUstate" : !cp->state_size ? "fmi2SerializedFMUstateSize"
                         : !cp->serialize ? "fmi2SerializeFMUstate" : !cp->deserialize ? "fmi2DeSerializeFMUstate"
                         : NULL;
        if (fn) {
            snprintf(why, n, "%s (%s) has no %s", cp->name, cp->model, fn);
            return 1;
        }
    }
    return 0;
}

/* a state of this instance, whole (1), or 0 with the refusal logged */
static int usable_state(Rig *r, const RigState *s, const char *call) {
    if (!s || !owns(r, s) || s->magic != RIG_STATE_MAGIC) {
        rig_log(r, fmi2Error, "logStatusError", "%s refused: not an FMU state of this GearRig instance (freed, "
                "taken before fmi2Reset, or another instance's: serialize it for that; instance unchanged)", call);
        return 0;
    }
    if (!s->complete) {
        rig_log(r, fmi2Error, "logStatusError", "%s refused: an fmi2GetFMUstate into this state failed part way "
                "(instance unchanged)", call);
        return 0;
    }
    return 1;
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Rig *r = (Rig *)c;
    RigState *s;
    char why[300];
    int i, fresh;
    if (!r) return fmi2Error;
    if (!FMUstate) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2GetFMUstate: argument FMUstate must not be NULL");
        return fmi2Error;
    }
    if (states_missing(r, why, sizeof why)) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2GetFMUstate: %s, so GearRig has no FMU state", why);
        return fmi2Error;
    }
    s = (RigState *)*FMUstate;
    if (s && (!owns(r, s) || s->magic != RIG_STATE_MAGIC)) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2GetFMUstate: *FMUstate is not an FMU state of this GearRig "
                "instance (pass NULL for a new one)");
        return fmi2Error;
    }
    fresh = s == NULL;
    if (fresh) {
        s = (RigState *)calloc(1, sizeof *s);
        if (!s || !remember(r, s)) {
            free(s);
            rig_log(r, fmi2Error, "logStatusError", "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
        s->magic = RIG_STATE_MAGIC;
    }
    s->complete = 0;
    for (i = 0; i < r->n_comps; i++) {
        Comp *cp = &r->comps[i];
        fmi2Status q = cp->get_state(cp->c, &s->comp[i]);
        if (q > fmi2Warning) {
            rig_log(r, fmi2Error, "logStatusError", "fmi2GetFMUstate: %s (%s) returned status %d", cp->name,
                    cp->model, (int)q);
            if (fresh) {
                forget(r, s);
                release_state(r, s);
            }
            return fmi2Error;
        }
    }
    s->state = r->state;
    s->outputs_valid = r->outputs_valid;
    s->k = r->k;
    s->t0 = r->t0;
    s->speed_rpm = r->speed_rpm;
    s->load_Nm = r->load_Nm;
    memcpy(s->slots, r->slots, sizeof s->slots);
    memcpy(s->islots, r->islots, sizeof s->islots);
    memcpy(s->failure, r->failure, sizeof s->failure);
    s->complete = 1;
    *FMUstate = s;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Rig *r = (Rig *)c;
    const RigState *s = (const RigState *)FMUstate;
    int i;
    if (!r) return fmi2Error;
    if (!usable_state(r, s, "fmi2SetFMUstate")) return fmi2Error;
    for (i = 0; i < r->n_comps; i++) {
        Comp *cp = &r->comps[i];
        fmi2Status q = cp->set_state(cp->c, s->comp[i]);
        if (q > fmi2Warning) {
            if (i == 0) {
                rig_log(r, fmi2Error, "logStatusError", "fmi2SetFMUstate refused: %s (%s) returned status %d "
                        "(instance unchanged)", cp->name, cp->model, (int)q);
                return fmi2Error;
            }
            rig_fail(r, "fmi2SetFMUstate: %s (%s) returned status %d after the components before it took their "
                     "states: the rig is not one state; reset it (fmi2Reset)", cp->name, cp->model, (int)q);
            return fmi2Error;
        }
    }
    r->state = s->state;
    r->outputs_valid = s->outputs_valid;
    r->k = s->k;
    r->t0 = s->t0;
    r->speed_rpm = s->speed_rpm;
    r->load_Nm = s->load_Nm;
    memcpy(r->slots, s->slots, sizeof r->slots);
    memcpy(r->islots, s->islots, sizeof r->islots);
    memcpy(r->failure, s->failure, sizeof r->failure);
    r->comp_error[0] = '\0';
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Rig *r = (Rig *)c;
    if (!r) return fmi2Error;
    if (!FMUstate || !*FMUstate) return fmi2OK;
    if (!owns(r, *FMUstate)) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2FreeFMUstate: not an FMU state of this GearRig instance "
                "(freed before, taken before fmi2Reset, or never one)");
        return fmi2Error;
    }
    forget(r, (RigState *)*FMUstate);
    release_state(r, (RigState *)*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* the serialized form's size (0 with the refusal logged): the rig's part and each component's */
static size_t serial_size(Rig *r, const RigState *s, size_t *comp_size, const char *call) {
    size_t total = strlen(RIG_STATE_HEADER) + strlen(r->guid) + 1 + 4 * 2 + 8 * 4 + 4 * 2 + 8 * r->n_slots +
                   4 * r->n_islots + 4 + strlen(s->failure);
    int i;
    for (i = 0; i < r->n_comps; i++) {
        Comp *cp = &r->comps[i];
        fmi2Status q = cp->state_size(cp->c, s->comp[i], &comp_size[i]);
        if (q > fmi2Warning || comp_size[i] > 0xffffffffUL) {
            rig_log(r, fmi2Error, "logStatusError", "%s: %s (%s): fmi2SerializedFMUstateSize returned status %d",
                    call, cp->name, cp->model, (int)q);
            return 0;
        }
        total += 4 + comp_size[i];
    }
    return total;
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Rig *r = (Rig *)c;
    size_t comp_size[MAX_COMPONENTS];
    if (!r) return fmi2Error;
    if (!size) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2SerializedFMUstateSize: argument size must not be NULL");
        return fmi2Error;
    }
    if (!usable_state(r, (const RigState *)FMUstate, "fmi2SerializedFMUstateSize")) return fmi2Error;
    *size = serial_size(r, (const RigState *)FMUstate, comp_size, "fmi2SerializedFMUstateSize");
    return *size ? fmi2OK : fmi2Error;
}

static unsigned char *put_u32(unsigned char *p, unsigned long x) {
    int k;
    for (k = 0; k < 4; k++) *p++ = (unsigned char)((x >> (8 * k)) & 0xffu);
    return p;
}

static unsigned char *put_f64(unsigned char *p, double x) {
    uint64_t u;
    int k;
    memcpy(&u, &x, 8);
    for (k = 0; k < 8; k++) *p++ = (unsigned char)((u >> (8 * k)) & 0xffu);
    return p;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte out[], size_t size) {
    Rig *r = (Rig *)c;
    const RigState *s = (const RigState *)FMUstate;
    size_t comp_size[MAX_COMPONENTS], need, i, len;
    unsigned char *p = (unsigned char *)out;
    int j;
    if (!r) return fmi2Error;
    if (!usable_state(r, s, "fmi2SerializeFMUstate")) return fmi2Error;
    need = serial_size(r, s, comp_size, "fmi2SerializeFMUstate");
    if (!need) return fmi2Error;
    if (!out || size < need) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: needs a buffer of %lu bytes (got %lu)",
                (unsigned long)need, (unsigned long)size);
        return fmi2Error;
    }
    len = strlen(RIG_STATE_HEADER);
    memcpy(p, RIG_STATE_HEADER, len);
    p += len;
    len = strlen(r->guid);
    memcpy(p, r->guid, len);
    p += len;
    *p++ = '\n';
    p = put_u32(p, (unsigned long)s->state);
    p = put_u32(p, (unsigned long)s->outputs_valid);
    p = put_f64(p, (double)s->k);
    p = put_f64(p, s->t0);
    p = put_f64(p, s->speed_rpm);
    p = put_f64(p, s->load_Nm);
    p = put_u32(p, (unsigned long)r->n_slots);
    p = put_u32(p, (unsigned long)r->n_islots);
    for (i = 0; i < r->n_slots; i++) p = put_f64(p, s->slots[i]);
    for (i = 0; i < r->n_islots; i++) p = put_u32(p, (unsigned long)(uint32_t)s->islots[i]);
    len = strlen(s->failure);
    p = put_u32(p, (unsigned long)len);
    memcpy(p, s->failure, len);
    p += len;
    for (j = 0; j < r->n_comps; j++) {
        Comp *cp = &r->comps[j];
        fmi2Status q;
        p = put_u32(p, (unsigned long)comp_size[j]);
        q = cp->serialize(cp->c, s->comp[j], (fmi2Byte *)p, comp_size[j]);
        if (q > fmi2Warning) {
            rig_log(r, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: %s (%s) returned status %d", cp->name,
                    cp->model, (int)q);
            return fmi2Error;
        }
        p += comp_size[j];
    }
    return fmi2OK;
}

typedef struct {
    const unsigned char *p, *end;
} Reader;

/* 1 and the next n bytes (at *at), or 0 if fewer are left */
static int take(Reader *rd, size_t n, const unsigned char **at) {
    if ((size_t)(rd->end - rd->p) < n) return 0;
    *at = rd->p;
    rd->p += n;
    return 1;
}

static int get_u32(Reader *rd, unsigned long *x) {
    const unsigned char *b;
    int k;
    if (!take(rd, 4, &b)) return 0;
    *x = 0;
    for (k = 0; k < 4; k++) *x |= (unsigned long)b[k] << (8 * k);
    return 1;
}

static int get_f64(Reader *rd, double *x) {
    const unsigned char *b;
    uint64_t u = 0;
    int k;
    if (!take(rd, 8, &b)) return 0;
    for (k = 0; k < 8; k++) u |= (uint64_t)b[k] << (8 * k);
    memcpy(x, &u, 8);
    return 1;
}

/* the serialized rig part into s (its components' states not yet); "" or why not */
static const char *read_rig_part(const Rig *r, Reader *rd, RigState *s) {
    const unsigned char *b;
    unsigned long state, valid, n_slots, n_islots, len, x;
    double k;
    size_t i, hl = strlen(RIG_STATE_HEADER), gl = strlen(r->guid);
    if (!take(rd, hl + gl + 1, &b) || memcmp(b, RIG_STATE_HEADER, hl) != 0 || memcmp(b + hl, r->guid, gl) != 0 ||
        b[hl + gl] != '\n')
        return "not a serialized state of this GearRig (it starts with the header 'GEARTE-RIGSTATE/1 <its GUID>')";
    if (!get_u32(rd, &state) || !get_u32(rd, &valid) || !get_f64(rd, &k) || !get_f64(rd, &s->t0) ||
        !get_f64(rd, &s->speed_rpm) || !get_f64(rd, &s->load_Nm) || !get_u32(rd, &n_slots) || !get_u32(rd, &n_islots))
        return "the state is cut short";
    if (state > TERMINATED) return "the state's lifecycle must be 0..4";
    if (valid > 1) return "the state's outputs-read flag must be 0 or 1";
    if (!(k >= 0.0 && k <= MAX_INNER_STEPS && k <= (double)LONG_MAX && k == floor(k)))
        return "the state's inner step count must be an integer in [0, 1e15]";
    if (!isfinite(s->t0) || !isfinite(s->speed_rpm) || !isfinite(s->load_Nm))
        return "the state's start time, speed_rpm and load_Nm must be finite";
    if (n_slots != r->n_slots || n_islots != r->n_islots)
        return "the state's coupling has other slots than this GearRig's (another rig.txt)";
    s->state = (int)state;
    s->outputs_valid = (int)valid;
    s->k = (long)k;
    for (i = 0; i < r->n_slots; i++)
        if (!get_f64(rd, &s->slots[i])) return "the state is cut short";
    for (i = 0; i < r->n_islots; i++) {
        if (!get_u32(rd, &x)) return "the state is cut short";
        s->islots[i] = x > 0x7fffffffUL ? -(int)(0xffffffffUL - x) - 1 : (int)x;   /* (two's complement) */
    }
    if (!get_u32(rd, &len) || len >= TEXT_SIZE || !take(rd, len, &b))
        return "the state's failure reason must be a text of less than 4096 bytes";
    for (i = 0; i < len; i++)
        if (b[i] < 0x20 || b[i] == 0x7f) return "the state's failure reason must have no control characters";
    memcpy(s->failure, b, len);
    s->failure[len] = '\0';
    return "";
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte in[], size_t size,
                                               fmi2FMUstate *FMUstate) {
    Rig *r = (Rig *)c;
    RigState *s, *old;
    Reader rd;
    const char *why;
    char missing[300];
    int i;
    if (!r) return fmi2Error;
    if (!in || !FMUstate) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate refused: serializedState and FMUstate "
                "must not be NULL");
        return fmi2Error;
    }
    if (states_missing(r, missing, sizeof missing)) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: %s, so GearRig has no FMU state", missing);
        return fmi2Error;
    }
    old = (RigState *)*FMUstate;
    if (old && (!owns(r, old) || old->magic != RIG_STATE_MAGIC)) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: *FMUstate is not an FMU state of this "
                "GearRig instance (pass NULL for a new one)");
        return fmi2Error;
    }
    s = (RigState *)calloc(1, sizeof *s);
    if (!s) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    s->magic = RIG_STATE_MAGIC;
    rd.p = (const unsigned char *)in;
    rd.end = rd.p + size;
    why = read_rig_part(r, &rd, s);
    for (i = 0; !why[0] && i < r->n_comps; i++) {
        Comp *cp = &r->comps[i];
        unsigned long n;
        const unsigned char *b;
        fmi2Status q;
        if (!get_u32(&rd, &n) || !take(&rd, n, &b)) {
            why = "the state is cut short";
            break;
        }
        q = cp->deserialize(cp->c, (const fmi2Byte *)b, n, &s->comp[i]);
        if (q > fmi2Warning) {
            snprintf(missing, sizeof missing, "%s (%s) refused its part (its message above)", cp->name, cp->model);
            why = missing;
        }
    }
    if (!why[0] && rd.p != rd.end) why = "the state has bytes after its last component's";
    if (why[0] || !remember(r, s)) {
        rig_log(r, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate refused: %s", why[0] ? why : "out of memory");
        release_state(r, s);
        return fmi2Error;
    }
    if (old) {   /* the host's state now holds the new one */
        forget(r, old);
        release_state(r, old);
    }
    s->complete = 1;
    *FMUstate = s;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                                    fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer o[], const fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer o[], fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }
/* FMI 2.0 (4.2.3): a status kind that is not available is answered with fmi2Discard (doStep never runs
 * asynchronously); fmi2LastSuccessfulTime and fmi2Terminated (false) are: the component FMUs' answers and
 * texts (fmu_src/gearte_native/src/fmu.c) */
static fmi2Status status_inquiry(fmi2Component c, const char *fname, fmi2StatusKind k, const void *v, int available) {
    static const char *const kinds[] = {"fmi2DoStepStatus", "fmi2PendingStatus", "fmi2LastSuccessfulTime",
                                        "fmi2Terminated"};
    Rig *r = (Rig *)c;
    if (!r) return fmi2Error;
    if (!v) {
        rig_log(r, fmi2Error, "logStatusError", "%s: argument value must not be NULL", fname);
        return fmi2Error;
    }
    if (available) return fmi2OK;
    rig_log(r, fmi2Discard, "logStatusDiscard", "%s: status kind %s (%d) is not available (doStep runs "
            "synchronously: canRunAsynchronuously=false)", fname, (unsigned)k < 4 ? kinds[k] : "(unknown)", (int)k);
    return fmi2Discard;
}
FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    return status_inquiry(c, "fmi2GetStatus", k, v, 0);
}
FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    fmi2Status q = status_inquiry(c, "fmi2GetRealStatus", k, v, k == fmi2LastSuccessfulTime);
    if (q == fmi2OK) *v = ((Rig *)c)->t0 + (double)((Rig *)c)->k * ((Rig *)c)->h;
    return q;
}
FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    return status_inquiry(c, "fmi2GetIntegerStatus", k, v, 0);
}
FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    fmi2Status q = status_inquiry(c, "fmi2GetBooleanStatus", k, v, k == fmi2Terminated);
    if (q == fmi2OK) *v = fmi2False;
    return q;
}
FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    return status_inquiry(c, "fmi2GetStringStatus", k, v, 0);
}
