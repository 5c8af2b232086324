/* pneuforce benchmark harnesses: what timing an exported controller's step on recorded inputs needs, shared by
   mpc_step_timing.c and smc_step_timing.c (the inputs read from a file of doubles, the times' median, p99, max). */
#ifndef PF_STEP_TIMING_H
#define PF_STEP_TIMING_H
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static int pf_cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The file's records of `rec` doubles; their count in *n. NULL when the file cannot be read. */
static double *pf_read_inputs(const char *path, int rec, long *n) {
    FILE *f = fopen(path, "rb");
    double *in;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    *n = ftell(f) / (long)(sizeof(double) * rec);
    rewind(f);
    in = malloc(sizeof(double) * rec * *n);
    if (fread(in, sizeof(double) * rec, *n, f) != (size_t)*n) { fclose(f); free(in); return NULL; }
    fclose(f);
    return in;
}

/* The command line's inputs (argv[1]: the file, argv[2]: repeats, default 5) and a buffer for every step's time;
   NULL, after the usage line, when they cannot be read. */
static double *pf_start(int argc, char **argv, int rec, long *n, long *reps, double **t) {
    double *in;
    *reps = argc > 2 ? atol(argv[2]) : 5;
    if (argc < 2 || !(in = pf_read_inputs(argv[1], rec, n))) {
        fprintf(stderr, "usage: %s inputs.bin [repeats]\n", argv[0]);
        return NULL;
    }
    *t = malloc(sizeof(double) * *n * *reps);
    return in;
}

static double pf_us(const struct timespec *a, const struct timespec *b) {
    return (b->tv_sec - a->tv_sec) * 1e6 + (b->tv_nsec - a->tv_nsec) * 1e-3;
}

/* Median, p99 and maximum of the `count` times [us], the count and a checksum of the commands. */
static void pf_report(double *t, long count, double checksum) {
    qsort(t, count, sizeof(double), pf_cmp);
    printf("%.3f %.3f %.3f %ld %.17g\n", t[count / 2], t[(long)(0.99 * count)], t[count - 1], count, checksum);
}
#endif
