/*
 * A minimal non-Python FMI 2.0 co-simulation host, the way a Modelica tool drives an FMU:
 * dlopen the binary, fmi2Instantiate, set start values in initialization mode, then a fixed-step
 * loop of fmi2SetReal / fmi2DoStep / fmi2GetReal; compiled with -DFMI_VERSION=3, the same host for
 * FMI 3.0 (fmi3InstantiateCoSimulation, fmi3SetFloat64, fmi3DoStep, ...). It reads its system from
 * a plain-text description (written by dipole_fmu.interop.native_host) on stdin:
 *
 *   fmu <name> <binary.so> <resource-uri (FMI 3.0: resource path)> <guid (FMI 3.0: instantiation token)>
 *   start <fmu#> <vr> <R|I> <value>
 *   connect <src fmu#> <src vr> <dst fmu#> <dst vr> <R|I>
 *   record <fmu#> <vr> <R|I>
 *   run <gauss-seidel|jacobi> <step> <n steps>
 *   every <n>      (optional: print every n-th communication point and the last; default 1)
 *
 * FMUs are numbered in file order; for Gauss-Seidel that order is the stepping order.
 * Output: one CSV line per communication point (time, then the recorded values, %.17g),
 * so that the caller can compare it bit for bit with its own master. On stderr, the seconds the
 * step loop took ("loop_seconds <s>", for the benchmark).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef FMI_VERSION
#define FMI_VERSION 2
#endif
#if FMI_VERSION == 3
#include "fmi3Functions.h"
typedef fmi3Instance Component;
typedef fmi3ValueReference ValueReference;
typedef fmi3Int32 Integer;
#define HOST "fmi3_host"
#else
#include "fmi2Functions.h"
typedef fmi2Component Component;
typedef fmi2ValueReference ValueReference;
typedef fmi2Integer Integer;
#define HOST "fmi2_host"
#endif

/* the same host for every platform the native FMUs are built for (Windows: under wine here) */
#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *library_symbol(Library lib, const char *name) { return (void *)(size_t)GetProcAddress(lib, name); }
static const char *library_error(void) {
    static char buf[64];
    snprintf(buf, sizeof buf, "Windows error %lu", (unsigned long)GetLastError());
    return buf;
}
static double seconds_now(void) {
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
}
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(Library lib, const char *name) { return dlsym(lib, name); }
static const char *library_error(void) { return dlerror(); }
static double seconds_now(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}
#endif

#define MAX_FMUS 8
#define MAX_ITEMS 256

/* the calls of the FMI version this host is compiled for */
#if FMI_VERSION == 3
#define CALLS(X)                                                                                          \
    X(fmi3InstantiateCoSimulation, instantiate) X(fmi3FreeInstance, freeInstance)                         \
    X(fmi3EnterInitializationMode, enterInit) X(fmi3ExitInitializationMode, exitInit)                    \
    X(fmi3Terminate, terminate) X(fmi3SetFloat64, setReal) X(fmi3GetFloat64, getReal)                    \
    X(fmi3SetInt32, setInteger) X(fmi3GetInt32, getInteger) X(fmi3DoStep, doStep)
#else
#define CALLS(X)                                                                                          \
    X(fmi2Instantiate, instantiate) X(fmi2FreeInstance, freeInstance) X(fmi2SetupExperiment, setupExperiment) \
    X(fmi2EnterInitializationMode, enterInit) X(fmi2ExitInitializationMode, exitInit)                    \
    X(fmi2Terminate, terminate) X(fmi2SetReal, setReal) X(fmi2GetReal, getReal)                          \
    X(fmi2SetInteger, setInteger) X(fmi2GetInteger, getInteger) X(fmi2DoStep, doStep)
#endif
#define MEMBER(call, member) call##TYPE *member;

typedef struct {
    char name[128];
    Library lib;
    Component c;
    CALLS(MEMBER)
} Fmu;

typedef struct { int fmu; ValueReference vr; char type; double value; } Start;
typedef struct { int src; ValueReference svr; int dst; ValueReference dvr; char type; double buf; } Link;
typedef struct { int fmu; ValueReference vr; char type; } Rec;

static Fmu fmus[MAX_FMUS];
static int nfmu = 0;

#if FMI_VERSION == 3
static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    fprintf(stderr, "status %d: %s\n", (int)status, message);
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char buf[8192];
    va_list ap;
    (void)env; (void)category;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);  /* FMI messages are printf formats */
    va_end(ap);
    fprintf(stderr, "[%s] status %d: %s\n", instance, (int)status, buf);
}
#endif

static void die(const char *what, const char *who) {
    fprintf(stderr, HOST ": %s failed for %s\n", what, who);
    exit(1);
}

#define CHECK(call, what, who) do { if ((int)(call) > 1 /* Warning */) die(what, who); } while (0)

static void *sym(Fmu *f, const char *name) {
    void *p = library_symbol(f->lib, name);
    if (!p) { fprintf(stderr, HOST ": %s missing in %s: %s\n", name, f->name, library_error()); exit(1); }
    return p;
}

/* FMI 3.0's gets and sets take the count of values once more, its doStep four out-arguments */
#if FMI_VERSION == 3
#define VALUES(n) , (n)
static int do_step(Fmu *f, double t, double h) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    int status = f->doStep(f->c, t, h, fmi3True, &event, &terminate, &early, &last);
    return status == 0 && (event || terminate || early) ? 3 : status;
}
#else
#define VALUES(n)
static int do_step(Fmu *f, double t, double h) { return f->doStep(f->c, t, h, fmi2True); }
#endif

static void get_value(Fmu *f, ValueReference vr, char type, double *out) {
    if (type == 'I') { Integer i; CHECK(f->getInteger(f->c, &vr, 1, &i VALUES(1)), "get Integer", f->name); *out = i; }
    else CHECK(f->getReal(f->c, &vr, 1, out VALUES(1)), "get Real", f->name);
}

static void set_value(Fmu *f, ValueReference vr, char type, double v) {
    if (type == 'I') { Integer i = (Integer)v; CHECK(f->setInteger(f->c, &vr, 1, &i VALUES(1)), "set Integer", f->name); }
    else CHECK(f->setReal(f->c, &vr, 1, &v VALUES(1)), "set Real", f->name);
}

#define LOAD(call, member) f->member = (call##TYPE *)sym(f, #call);

int main(void) {
    static Start starts[MAX_ITEMS]; static Link links[MAX_ITEMS]; static Rec recs[MAX_ITEMS];
    int nstart = 0, nlink = 0, nrec = 0;
    char kind[32], algorithm[32] = "";
    double h = 0.0; long nsteps = 0, every = 1;
    double loop_start;
#if FMI_VERSION == 2
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
#endif

    while (scanf("%31s", kind) == 1) {
        if (!strcmp(kind, "fmu")) {
            char so[4096], uri[4096], guid[256];
            Fmu *f = &fmus[nfmu];
            if (scanf("%127s %4095s %4095s %255s", f->name, so, uri, guid) != 4) die("parse", "fmu line");
            f->lib = open_library(so);
            if (!f->lib) { fprintf(stderr, HOST ": cannot load %s: %s\n", so, library_error()); return 1; }
            CALLS(LOAD)
#if FMI_VERSION == 3
            f->c = f->instantiate(f->name, guid, uri, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, logger3,
                                  NULL);
#else
            f->c = f->instantiate(f->name, fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
#endif
            if (!f->c) die("instantiate", f->name);
            nfmu++;
        } else if (!strcmp(kind, "start")) {
            Start *s = &starts[nstart++];
            if (scanf("%d %u %c %lf", &s->fmu, &s->vr, &s->type, &s->value) != 4) die("parse", "start line");
        } else if (!strcmp(kind, "connect")) {
            Link *l = &links[nlink++];
            if (scanf("%d %u %d %u %c", &l->src, &l->svr, &l->dst, &l->dvr, &l->type) != 5) die("parse", "connect line");
        } else if (!strcmp(kind, "record")) {
            Rec *r = &recs[nrec++];
            if (scanf("%d %u %c", &r->fmu, &r->vr, &r->type) != 3) die("parse", "record line");
        } else if (!strcmp(kind, "run")) {
            if (scanf("%31s %lf %ld", algorithm, &h, &nsteps) != 3) die("parse", "run line");
        } else if (!strcmp(kind, "every")) {
            if (scanf("%ld", &every) != 1 || every < 1) die("parse", "every line");
        } else die("parse", kind);
    }

    /* initialization: start values, then propagate initial outputs in order */
    for (int i = 0; i < nfmu; i++) {
#if FMI_VERSION == 3
        CHECK(fmus[i].enterInit(fmus[i].c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "enter initialization", fmus[i].name);
#else
        CHECK(fmus[i].setupExperiment(fmus[i].c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment", fmus[i].name);
        CHECK(fmus[i].enterInit(fmus[i].c), "fmi2EnterInitializationMode", fmus[i].name);
#endif
    }
    for (int i = 0; i < nstart; i++) set_value(&fmus[starts[i].fmu], starts[i].vr, starts[i].type, starts[i].value);
    for (int pass = 0; pass < 2; pass++) {
        for (int i = 0; i < nlink; i++) {
            get_value(&fmus[links[i].src], links[i].svr, links[i].type, &links[i].buf);
            set_value(&fmus[links[i].dst], links[i].dvr, links[i].type, links[i].buf);
        }
        if (pass == 0) for (int i = 0; i < nfmu; i++) CHECK(fmus[i].exitInit(fmus[i].c), "exit initialization", fmus[i].name);
    }

    int jacobi = !strcmp(algorithm, "jacobi");
    loop_start = seconds_now();
    for (long k = 0; k <= nsteps; k++) {
        double t = k * h, v;
        if (k % every == 0 || k == nsteps) {
            printf("%.17g", t);
            for (int i = 0; i < nrec; i++) { get_value(&fmus[recs[i].fmu], recs[i].vr, recs[i].type, &v); printf(",%.17g", v); }
            printf("\n");
        }
        if (k == nsteps) break;
        if (jacobi) {
            for (int i = 0; i < nlink; i++) get_value(&fmus[links[i].src], links[i].svr, links[i].type, &links[i].buf);
            for (int i = 0; i < nlink; i++) set_value(&fmus[links[i].dst], links[i].dvr, links[i].type, links[i].buf);
            for (int f = 0; f < nfmu; f++) CHECK(do_step(&fmus[f], t, h), "doStep", fmus[f].name);
        } else {
            for (int f = 0; f < nfmu; f++) {
                for (int i = 0; i < nlink; i++) {
                    if (links[i].dst != f) continue;
                    get_value(&fmus[links[i].src], links[i].svr, links[i].type, &links[i].buf);
                    set_value(&fmus[f], links[i].dvr, links[i].type, links[i].buf);
                }
                CHECK(do_step(&fmus[f], t, h), "doStep", fmus[f].name);
            }
        }
    }
    fprintf(stderr, "loop_seconds %.9f\n", seconds_now() - loop_start);
    for (int i = 0; i < nfmu; i++) {
        fmus[i].terminate(fmus[i].c);
        fmus[i].freeInstance(fmus[i].c);
    }
    fflush(stdout);
    return 0;
}
