/* See plain_model.h. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>

#include "model.h"
#include "plain_model.h"

double seconds_now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* what the model's parameter checks call (instance.c's, not linked: nothing is checked) */
void require_positive(Problems *p, const ModelState *s, int index) { (void)p, (void)s, (void)index; }
void require_finite(Problems *p, const ModelState *s, int index) { (void)p, (void)s, (void)index; }
void add_problem(Problems *p, unsigned long names, const char *format, ...) { (void)p, (void)names, (void)format; }
const char *format_real(char buf[32], double value) {
    snprintf(buf, 32, "%.17g", value);
    return buf;
}
