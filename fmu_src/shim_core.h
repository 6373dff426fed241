/*
 * What both status shims (fmi2_status_shim.c, fmi3_status_shim.c) share: what they read from the
 * FMU's resources folder before they instantiate pythonfmu's binary, and the rules they keep
 * themselves because pythonfmu's binary cannot (it crashes or aborts the host instead):
 *
 * - after a fatal status no call but freeing the instance reaches the inner binary;
 * - FMU states are handed out as the shim's own handles, held in a list per instance: a pointer
 *   the instance did not hand out (NULL, freed, another FMU's) is refused without being read;
 * - a serialized state starts with a header naming the FMU (its instantiation token) and the
 *   length of pythonfmu's bytes, so that bytes of another FMU, truncated or garbage, are refused
 *   at deserialization as the native FMUs refuse them;
 * - the messages of what the shim refuses are those of the native FMUs (the same model name, call
 *   names and variable table).
 *
 * The resource location is FMI 2.0's resource URI (file:///..., file:/..., percent-encoded) or FMI 3.0's
 * resource path (a directory path).
 */
#ifndef DIPOLE_SHIM_CORE_H
#define DIPOLE_SHIM_CORE_H

#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* load(), the inner binary's load, once and under a lock: two hosts' threads instantiating at once
   load it once (load leaves nothing half set when it fails) */
static const char *shim_load_once(const char *(*load)(void)) {
    static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
    const char *err;
    pthread_mutex_lock(&lock);
    err = load();
    pthread_mutex_unlock(&lock);
    return err;
}

/* pythonfmu's exit-time use-after-free, kept out of every host. pythonfmu 0.7 and pythonfmu3 0.3.4
   keep their interpreter state in a static std::shared_ptr (PySlaveInstance.cpp) that two things
   release at exit: its C++ static destructor (an exit handler, registered when the binary is loaded)
   and finalizePythonInterpreter (`pyState = nullptr`, called by the binary's
   __attribute__((destructor)), which runs later, in _dl_fini). The second release reads and
   decrements the control block the first one freed: memcheck's invalid reads, and glibc's
   "corrupted unsorted chunks" / "corrupted double-linked list" aborts when that chunk lies in a
   free list. The shim calls finalizePythonInterpreter itself from an exit handler registered after
   loading the inner binary, so that it runs before that static destructor (exit handlers run in
   reverse order of registration): the pointer is then null for both later releases, and the
   interpreter is finalized (or, in a Python host, left to its owner) exactly as before, only once.
   The shim makes itself undeletable first (RTLD_NODELETE): the handler is the shim's code, and
   glibc runs a library's exit handlers when the library is unloaded, which would finalize the
   interpreter under the other FMUs of a C host; the inner binary is never unloaded either.
   `own` is the shim's own file, `inner` the handle of the loaded inner binary. */
static void (*shim_inner_finalize)(void) = NULL;

static void shim_finalize_inner(void) {
    if (shim_inner_finalize) shim_inner_finalize();
}

static void shim_guard_exit(const char *own, void *inner) {
    if (shim_inner_finalize || !dlopen(own, RTLD_LAZY | RTLD_NOLOAD | RTLD_NODELETE)) return;
    shim_inner_finalize = (void (*)(void))dlsym(inner, "finalizePythonInterpreter");
    if (shim_inner_finalize) atexit(shim_finalize_inner);
}

/* the resources folder of a resource location, decoded, without a trailing separator; returns 0 if
   it does not fit. A URI is file:///path, file://localhost/path or file:/path (RFC 8089's forms; FMI
   2.0 hosts pass each), percent-encoded; anything else is taken as a path (FMI 3.0's resourcePath) */
static int resource_dir(const char *location, char *dir, size_t size) {
    const char *p = location ? location : "";
    size_t n = 0;
    int uri = !strncmp(p, "file:", 5);
    if (uri) p += 5;
    if (uri && !strncmp(p, "//", 2)) {
        p += 2;
        if (!strncmp(p, "localhost/", 10)) p += 9;
    }
    for (; *p; p++) { /* percent-decoding of a URI */
        if (n + 1 >= size) return 0;
        if (uri && *p == '%' && p[1] && p[2]) { char hex[3] = {p[1], p[2], 0}; dir[n++] = (char)strtol(hex, NULL, 16); p += 2; }
        else dir[n++] = *p;
    }
    dir[n] = 0;
    if (n && dir[n - 1] == '/') dir[--n] = 0;
    return 1;
}

/* the path of a file in the resources folder; returns 0 if it does not fit */
static int resource_file(const char *location, const char *name, char *path, size_t size) {
    size_t n;
    if (!resource_dir(location, path, size)) return 0;
    n = strlen(path);
    return snprintf(path + n, size - n, "/%s", name) < (int)(size - n);
}

/* the location as pythonfmu's binary reads it: "file://" and the decoded folder (it strips those 7
   characters and neither decodes nor knows file:/ or file://localhost/) */
static int inner_resource_uri(const char *location, char *uri, size_t size) {
    if (size < 8) return 0;
    memcpy(uri, "file://", 8);
    return resource_dir(location, uri + 7, size - 7);
}

/* resources/dipole_shim.txt, written by the build (dipole_fmu.packaging.pythonfmu): the instantiation
   token (FMI 2.0: GUID), the model name, the value reference of FMI 3.0's time (-1 in FMI 2.0), the
   value reference of the first variable, the number of variables and then one line per value
   reference from the first on: its type (as the standard names it) and its name */
#define SHIM_MAX_VARIABLES 64
typedef struct {
    char token[128];
    char model[128];
    long time_vr;
    long first_vr; /* the value reference of type[0], name[0] */
    long n;
    char type[SHIM_MAX_VARIABLES][16];
    char name[SHIM_MAX_VARIABLES][64];
} ShimInfo;

static int read_shim_info(const char *location, ShimInfo *info) {
    char path[4096], line[256];
    long i;
    FILE *f;
    memset(info, 0, sizeof *info);
    info->time_vr = -1;
    if (!resource_file(location, "dipole_shim.txt", path, sizeof path)) return 0;
    f = fopen(path, "r");
    if (!f) return 0;
    if (fgets(info->token, sizeof info->token, f)) info->token[strcspn(info->token, "\r\n")] = 0;
    if (fgets(info->model, sizeof info->model, f)) info->model[strcspn(info->model, "\r\n")] = 0;
    if (fgets(line, sizeof line, f)) info->time_vr = strtol(line, NULL, 10);
    if (fgets(line, sizeof line, f)) info->first_vr = strtol(line, NULL, 10);
    if (fgets(line, sizeof line, f)) info->n = strtol(line, NULL, 10);
    if (info->n < 0 || info->n > SHIM_MAX_VARIABLES) info->n = 0;
    for (i = 0; i < info->n && fgets(line, sizeof line, f); i++) {
        if (sscanf(line, "%15s %63s", info->type[i], info->name[i]) != 2) break;
    }
    fclose(f);
    if (i < info->n) info->n = i;
    return info->token[0] && info->model[0];
}

/* does resources/<module>.py exist for the module named in resources/slavemodule.txt? (pythonfmu's
   binary crashes the process when it does not) */
static int script_present(const char *location) {
    char path[4096], module[256];
    int ok;
    FILE *f;
    if (!resource_file(location, "slavemodule.txt", path, sizeof path)) return 0;
    f = fopen(path, "r");
    if (!f) return 0;
    ok = fgets(module, sizeof module, f) != NULL;
    fclose(f);
    if (!ok) return 0;
    module[strcspn(module, "\r\n")] = 0;
    strncat(module, ".py", sizeof module - strlen(module) - 1);
    if (!resource_file(location, module, path, sizeof path)) return 0;
    f = fopen(path, "r");
    if (f) fclose(f);
    return f != NULL;
}

/* -- what the shim keeps per instance -------------------------------------------------------- */
typedef struct ShimHeld {
    struct ShimHeld *next;
    void *inner; /* pythonfmu's state */
} ShimHeld;

typedef void (*ShimLog)(void *shim, int status, const char *message);

typedef struct {
    ShimInfo info;
    int fatal;         /* a call returned a fatal status: only freeing the instance is allowed */
    int inner_fatal;   /* the inner binary itself returned it (pythonfmu then released the Python objects,
                          and would release them again when freed: the shim frees only its own) */
    ShimHeld *states;  /* the handles given out (a handle is the ShimHeld pointer) */
    ShimLog log;
    void *shim;        /* the version's own struct, for log */
} ShimCore;

#define SHIM_STATUS_ERROR 3
#define SHIM_STATUS_FATAL 4

/* an error message in the native FMUs' form ("<Model>: <text>"); returns the error status */
static int shim_refuse(ShimCore *core, const char *format, ...) {
    char buf[4096];
    int n;
    va_list ap;
    n = snprintf(buf, sizeof buf, "%s: ", core->info.model);
    va_start(ap, format);
    vsnprintf(buf + n, sizeof buf - (size_t)n, format, ap);
    va_end(ap);
    core->log(core->shim, SHIM_STATUS_ERROR, buf);
    return SHIM_STATUS_ERROR;
}

/* the instance may still be called (else the call is refused: only freeing it is allowed) */
static int shim_usable(ShimCore *core, const char *prefix, const char *call) {
    if (!core->fatal) return 1;
    shim_refuse(core, "%s: the instance is unusable after %sFatal (only %sFreeInstance is allowed)", call, prefix, prefix);
    return 0;
}

/* remember a fatal status of the inner binary; returns the status */
static int shim_status(ShimCore *core, int status) {
    if (status >= SHIM_STATUS_FATAL) core->fatal = 1;
    return status;
}

/* why value reference vr is refused by a call for `want` values (the native FMUs' words) */
static void shim_bad_reference(ShimCore *core, const char *call, unsigned int vr, const char *want) {
    long i = (long)vr - core->info.first_vr;
    if (i >= 0 && i < core->info.n)
        shim_refuse(core, "%s: value reference %u is %s (%s), not %s", call, vr, core->info.type[i],
                    core->info.name[i], want);
    else if ((long)vr == core->info.time_vr)
        shim_refuse(core, "%s: value reference %u is time, the independent variable (read with fmi3GetFloat64, "
                    "never set), not %s", call, vr, want);
    else
        shim_refuse(core, "%s: value reference %u is no variable, not %s", call, vr, want);
}

/* a type the model has no variable of: every value reference is refused */
static int shim_no_such_type(ShimCore *core, const char *call, const char *type, const unsigned int vr[], size_t nvr) {
    size_t i;
    if (nvr && !vr) return shim_refuse(core, "%s: null pointer for %u values", call, (unsigned)nvr);
    for (i = 0; i < nvr; i++) shim_bad_reference(core, call, vr[i], type);
    return nvr ? SHIM_STATUS_ERROR : 0;
}

/* -- FMU states ------------------------------------------------------------------------------ */
static ShimHeld *shim_held(ShimCore *core, const void *handle) {
    ShimHeld *h;
    for (h = core->states; h; h = h->next)
        if ((const void *)h == handle) return h;
    return NULL;
}

static int shim_not_held(ShimCore *core, const char *call, const void *handle) {
    if (!handle) return shim_refuse(core, "%s refused: null state", call);
    return shim_refuse(core, "%s refused: not a state this instance made (or freed already)", call);
}

static ShimHeld *shim_hold(ShimCore *core, void *inner) {
    ShimHeld *h = (ShimHeld *)calloc(1, sizeof *h);
    if (!h) return NULL;
    h->inner = inner;
    h->next = core->states;
    core->states = h;
    return h;
}

/* frees one of pythonfmu's states (the version's fmiXFreeFMUState on the inner instance) */
typedef void (*ShimFreeInner)(void *shim, void **inner);

/* pythonfmu's state `inner` behind the handle *handle: a given (held) handle is reused, its old
   inner state freed; else a new handle. Returns 0 when out of memory (inner freed, *handle kept). */
static int shim_keep(ShimCore *core, void **handle, void *inner, ShimFreeInner free_inner) {
    ShimHeld *h = *handle ? (ShimHeld *)*handle : NULL;
    if (h) {
        free_inner(core->shim, &h->inner);
        h->inner = inner;
        return 1;
    }
    h = shim_hold(core, inner);
    if (!h) {
        free_inner(core->shim, &inner);
        return 0;
    }
    *handle = h;
    return 1;
}

/* unlink a held state (the caller frees the inner one) */
static void shim_release(ShimCore *core, ShimHeld *held) {
    ShimHeld **p;
    for (p = &core->states; *p; p = &(*p)->next) {
        if (*p == held) {
            *p = held->next;
            free(held);
            return;
        }
    }
}

/* a serialized state: this header, then pythonfmu's bytes */
#define SHIM_STATE_MAGIC "DIPOLEPY"
typedef struct {
    char magic[8];
    char token[64];
    uint64_t length; /* of pythonfmu's bytes after the header */
} ShimStateHeader;

static void shim_state_header(const ShimCore *core, ShimStateHeader *header, size_t length) {
    memset(header, 0, sizeof *header);
    memcpy(header->magic, SHIM_STATE_MAGIC, sizeof header->magic);
    strncpy(header->token, core->info.token, sizeof header->token - 1);
    header->length = (uint64_t)length;
}

/* 1 if bytes are a serialized state of this FMU (else refused) */
static int shim_state_bytes(ShimCore *core, const char *call, const unsigned char *bytes, size_t size) {
    ShimStateHeader header, ours;
    if (size < sizeof header)
        return shim_refuse(core, "%s refused: %u bytes are no serialized state of %s", call, (unsigned)size,
                           core->info.model), 0;
    memcpy(&header, bytes, sizeof header);
    shim_state_header(core, &ours, size - sizeof header);
    if (memcmp(header.magic, ours.magic, sizeof ours.magic) || memcmp(header.token, ours.token, sizeof ours.token))
        return shim_refuse(core, "%s refused: not a state of %s (it is of another FMU or build)", call,
                           core->info.model), 0;
    if (header.length != ours.length)
        return shim_refuse(core, "%s refused: %u bytes are no serialized state of %s (its header says %u)", call,
                           (unsigned)size, core->info.model, (unsigned)(header.length + sizeof header)), 0;
    return 1;
}

#endif
