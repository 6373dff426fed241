/*
 * What both status shims (fmi2_status_shim.c, fmi3_status_shim.c) read from the FMU's resources
 * folder before they instantiate pythonfmu's binary. The location is FMI 2.0's resource URI
 * (file:///..., percent-encoded) or FMI 3.0's resource path (a directory path).
 */
#ifndef DIPOLE_SHIM_RESOURCES_H
#define DIPOLE_SHIM_RESOURCES_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the path of a file in the resources folder; returns 0 if it does not fit */
static int resource_file(const char *location, const char *name, char *path, size_t size) {
    const char *p = location ? location : "";
    size_t n = 0;
    int uri = !strncmp(p, "file://", 7);
    if (uri) p += 7;
    if (uri && !strncmp(p, "localhost/", 10)) p += 9;
    for (; *p && n + 1 < size; p++) { /* percent-decoding of a URI */
        if (uri && *p == '%' && p[1] && p[2]) { char hex[3] = {p[1], p[2], 0}; path[n++] = (char)strtol(hex, NULL, 16); p += 2; }
        else path[n++] = *p;
    }
    path[n] = 0;
    if (n && path[n - 1] == '/') path[--n] = 0;
    return snprintf(path + n, size - n, "/%s", name) < (int)(size - n);
}

/* resources/dipole_shim.txt: line 1 the value reference of the model's "error_reporting", line 2
   the GUID (FMI 3.0: instantiation token) of the FMU's modelDescription.xml, line 3 (FMI 3.0) the
   value reference of "time"; returns line 1, or -1 (and *more -1 when line 3 is missing) */
static long read_shim_info(const char *location, char *token, size_t token_size, long *more) {
    char path[4096], line[128];
    long vr = -1;
    FILE *f;
    token[0] = 0;
    *more = -1;
    if (!resource_file(location, "dipole_shim.txt", path, sizeof path)) return -1;
    f = fopen(path, "r");
    if (!f) return -1;
    if (fgets(line, sizeof line, f)) vr = strtol(line, NULL, 10);
    if (fgets(token, (int)token_size, f)) token[strcspn(token, "\r\n")] = 0;
    if (fgets(line, sizeof line, f)) *more = strtol(line, NULL, 10);
    fclose(f);
    return vr;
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

#endif
