/* gearte_host: a small FMI 2.0 co-simulation importer in C99, shipped for the tests of the native
 * FMUs (Linux: dlopen; win64: LoadLibrary). It loads an FMU already extracted to a folder, instantiates
 * it, sets start values, steps it at a fixed communication step and writes the outputs as CSV. No
 * model description parsing: the caller names the value references (the tests read them with fmpy).
 *
 *   gearte_host DIR MODEL_IDENTIFIER GUID STOP_TIME STEP_SIZE OUT.csv [options]
 *     --real VR=VALUE        set a Real start value (likewise --int VR=VALUE, --bool VR=0|1)
 *     --sine VR=OFFSET,AMPLITUDE,FREQUENCY_HZ
 *                            drive Real input VR with OFFSET + AMPLITUDE sin(2 pi FREQUENCY_HZ t),
 *                            set before each step at its start time t
 *     --output VR=NAME       record Real output VR as column NAME (repeat; in order)
 *   gearte_host --source-sha256    the hash of the sources it was built from (gearte_native.source_sha256)
 *
 * The CSV has a header "time,NAME,..." and one row at t = 0 (after initialisation) and one after each
 * step, every number with 17 significant digits. Exit status 0, 1 if the FMU refused a call (its
 * messages are on stderr), 2 for a bad command line.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
#define PLATFORM "win64"
#define SUFFIX ".dll"
#define SEP "\\"
#else
#include <dlfcn.h>
#define PLATFORM "linux64"
#define SUFFIX ".so"
#define SEP "/"
#endif

#include "../src/fmi2_api.h"

#ifndef GEARTE_SOURCE_SHA256
#error GEARTE_SOURCE_SHA256 must be defined by the build (gearte_native/build.sh)
#endif
static const char SOURCE_SHA256[] = GEARTE_SOURCE_SHA256;

#define MAX_ITEMS 256
#define PATH_SIZE 4096

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category ? category : "", name ? name : "", (int)status);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void *load(const char *path) {
#if defined(_WIN32)
    return (void *)LoadLibraryA(path);
#else
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
}

/* a function of the library (copied bit for bit: ISO C has no object-to-function pointer cast) */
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

static int usage(const char *why) {
    fprintf(stderr, "gearte_host: %s\nusage: gearte_host DIR MODEL_IDENTIFIER GUID STOP_TIME STEP_SIZE OUT.csv "
                    "[--real VR=V] [--int VR=V] [--bool VR=0|1] [--sine VR=OFFSET,AMPLITUDE,FREQUENCY_HZ] "
                    "[--output VR=NAME]...\n", why);
    return 2;
}

/* "VR=REST": the value reference and a pointer to REST; 0 if malformed */
static int split(const char *arg, fmi2ValueReference *vr, const char **rest) {
    char *end;
    unsigned long x = strtoul(arg, &end, 10);
    if (end == arg || *end != '=' || x > 0xffffffffUL) return 0;
    *vr = (fmi2ValueReference)x;
    *rest = end + 1;
    return 1;
}

static int number(const char *text, double *x) {
    char *end;
    *x = strtod(text, &end);
    return end != text && *end == '\0';
}

#define CHECK(call, what)                                                                             \
    do {                                                                                              \
        fmi2Status _s = (call);                                                                       \
        if (_s > fmi2Warning) {                                                                       \
            fprintf(stderr, "gearte_host: %s returned status %d\n", what, (int)_s);                   \
            status = 1;                                                                               \
            goto done;                                                                                \
        }                                                                                             \
    } while (0)

int main(int argc, char **argv) {
    static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference real_vr[MAX_ITEMS], int_vr[MAX_ITEMS], sine_vr[MAX_ITEMS], out_vr[MAX_ITEMS];
    double real_v[MAX_ITEMS], sine_off[MAX_ITEMS], sine_amp[MAX_ITEMS], sine_f[MAX_ITEMS], out_v[MAX_ITEMS];
    fmi2Integer int_v[MAX_ITEMS];
    const char *out_name[MAX_ITEMS];
    size_t n_real = 0, n_int = 0, n_sine = 0, n_out = 0, i;
    char path[PATH_SIZE], uri[PATH_SIZE + 16];
    double stop, h, t;
    long k, n_steps;
    int a, status = 0;
    void *lib;
    FILE *csv = NULL;
    fmi2Component c = NULL;
    Instantiate_t instantiate;
    FreeInstance_t free_instance;
    SetupExperiment_t setup;
    Lifecycle_t enter_init, exit_init, terminate;
    SetReal_t set_real;
    SetInteger_t set_integer, set_boolean;
    GetReal_t get_real;
    DoStep_t do_step;

    if (argc == 2 && strcmp(argv[1], "--source-sha256") == 0) {
        printf("%s\n", SOURCE_SHA256);
        return 0;
    }
    if (argc < 7) return usage("too few arguments");
    if (!number(argv[4], &stop) || !number(argv[5], &h) || !(h > 0.0) || !(stop >= 0.0))
        return usage("STOP_TIME must be >= 0 and STEP_SIZE > 0");
    for (a = 7; a < argc; a++) {
        fmi2ValueReference vr;
        const char *rest;
        double x;
        if (a + 1 >= argc || !split(argv[a + 1], &vr, &rest)) return usage("an option needs VR=VALUE");
        if (n_real >= MAX_ITEMS || n_int >= MAX_ITEMS || n_sine >= MAX_ITEMS || n_out >= MAX_ITEMS)
            return usage("too many options");
        if (strcmp(argv[a], "--real") == 0) {
            if (!number(rest, &x)) return usage("--real needs a number");
            real_vr[n_real] = vr;
            real_v[n_real++] = x;
        } else if (strcmp(argv[a], "--int") == 0 || strcmp(argv[a], "--bool") == 0) {
            if (!number(rest, &x) || x != floor(x) || fabs(x) > 2147483647.0) return usage("--int/--bool needs an integer");
            int_vr[n_int] = vr | (strcmp(argv[a], "--bool") == 0 ? 0x80000000u : 0u);
            int_v[n_int++] = (fmi2Integer)x;
        } else if (strcmp(argv[a], "--sine") == 0) {
            if (sscanf(rest, "%lf,%lf,%lf", &sine_off[n_sine], &sine_amp[n_sine], &sine_f[n_sine]) != 3)
                return usage("--sine needs OFFSET,AMPLITUDE,FREQUENCY_HZ");
            sine_vr[n_sine++] = vr;
        } else if (strcmp(argv[a], "--output") == 0) {
            out_vr[n_out] = vr;
            out_name[n_out++] = rest;
        } else {
            return usage("unknown option");
        }
        a++;
    }
    snprintf(path, sizeof path, "%s" SEP "binaries" SEP PLATFORM SEP "%s" SUFFIX, argv[1], argv[2]);
    lib = load(path);
    if (!lib) {
        fprintf(stderr, "gearte_host: cannot load %s\n", path);
        return 1;
    }
    instantiate = (Instantiate_t)symbol(lib, "fmi2Instantiate");
    free_instance = (FreeInstance_t)symbol(lib, "fmi2FreeInstance");
    setup = (SetupExperiment_t)symbol(lib, "fmi2SetupExperiment");
    enter_init = (Lifecycle_t)symbol(lib, "fmi2EnterInitializationMode");
    exit_init = (Lifecycle_t)symbol(lib, "fmi2ExitInitializationMode");
    terminate = (Lifecycle_t)symbol(lib, "fmi2Terminate");
    set_real = (SetReal_t)symbol(lib, "fmi2SetReal");
    set_integer = (SetInteger_t)symbol(lib, "fmi2SetInteger");
    set_boolean = (SetInteger_t)symbol(lib, "fmi2SetBoolean");
    get_real = (GetReal_t)symbol(lib, "fmi2GetReal");
    do_step = (DoStep_t)symbol(lib, "fmi2DoStep");
    if (!instantiate || !free_instance || !setup || !enter_init || !exit_init || !terminate || !set_real ||
        !set_integer || !set_boolean || !get_real || !do_step) {
        fprintf(stderr, "gearte_host: %s lacks an FMI 2.0 CS function\n", path);
        return 1;
    }
    /* file:///C:\x/resources (win64: a drive path) or file:///x/resources (an absolute POSIX path) */
    snprintf(uri, sizeof uri, "%s%s/resources", argv[1][0] == '/' ? "file://" : "file:///", argv[1]);
    c = instantiate(argv[2], fmi2CoSimulation, argv[3], uri, &callbacks, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "gearte_host: fmi2Instantiate failed\n");
        return 1;
    }
    for (i = 0; i < n_real; i++) CHECK(set_real(c, &real_vr[i], 1, &real_v[i]), "fmi2SetReal");
    for (i = 0; i < n_int; i++) {
        fmi2ValueReference vr = int_vr[i] & 0x7fffffffu;
        if (int_vr[i] & 0x80000000u)
            CHECK(set_boolean(c, &vr, 1, &int_v[i]), "fmi2SetBoolean");
        else
            CHECK(set_integer(c, &vr, 1, &int_v[i]), "fmi2SetInteger");
    }
    for (i = 0; i < n_sine; i++) {
        double x = sine_off[i];
        CHECK(set_real(c, &sine_vr[i], 1, &x), "fmi2SetReal");
    }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop), "fmi2SetupExperiment");
    CHECK(enter_init(c), "fmi2EnterInitializationMode");
    CHECK(exit_init(c), "fmi2ExitInitializationMode");
    csv = fopen(argv[6], "w");
    if (!csv) {
        fprintf(stderr, "gearte_host: cannot write %s\n", argv[6]);
        status = 1;
        goto done;
    }
    fprintf(csv, "time");
    for (i = 0; i < n_out; i++) fprintf(csv, ",%s", out_name[i]);
    fputc('\n', csv);
    n_steps = (long)floor(stop / h + 0.5);
    for (k = 0;; k++) {
        t = (double)k * h;
        if (n_out) CHECK(get_real(c, out_vr, n_out, out_v), "fmi2GetReal");
        fprintf(csv, "%.17g", t);
        for (i = 0; i < n_out; i++) fprintf(csv, ",%.17g", out_v[i]);
        fputc('\n', csv);
        if (k >= n_steps) break;
        for (i = 0; i < n_sine; i++) {
            double x = sine_off[i] + sine_amp[i] * sin(2.0 * 3.141592653589793 * sine_f[i] * t);
            CHECK(set_real(c, &sine_vr[i], 1, &x), "fmi2SetReal");
        }
        CHECK(do_step(c, t, h, fmi2True), "fmi2DoStep");
    }
    CHECK(terminate(c), "fmi2Terminate");
done:
    if (csv && fclose(csv) != 0) status = 1;
    if (c) free_instance(c);
    return status;
}
