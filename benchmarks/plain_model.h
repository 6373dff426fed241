/*
 * What the plain C programs of the benchmarks (plain_loop.c, plain_sweep.c) link beside the native
 * controller FMU's model sources: the functions instance.c gives the model (its parameter checks
 * and messages; the programs check nothing) and a monotonic clock.
 */
#ifndef PLAIN_MODEL_H
#define PLAIN_MODEL_H

/* seconds of a monotonic clock */
double seconds_now(void);

#endif
