/* pneuforce benchmark harness: time pf_smc_step of an exported sliding-mode law on recorded inputs.
   Reads binary doubles from argv[1]: per sample the three measurements, the six rod values and the reference.
   Prints the median, p99 and maximum step time [us] over the file's samples, repeated argv[2] times. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "pneuforce_smc.h"

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    pf_smc_state s;
    const int rec = 10;
    FILE *f;
    double *in, *t, V = 0.0;
    long n, k, r, reps = argc > 2 ? atol(argv[2]) : 5;
    struct timespec a, b;
    if (argc < 2 || !(f = fopen(argv[1], "rb"))) { fprintf(stderr, "usage: %s inputs.bin [repeats]\n", argv[0]); return 2; }
    fseek(f, 0, SEEK_END);
    n = ftell(f) / (long)(sizeof(double) * rec);
    rewind(f);
    in = malloc(sizeof(double) * rec * n);
    t = malloc(sizeof(double) * n * reps);
    if (fread(in, sizeof(double) * rec, n, f) != (size_t)n) return 3;
    fclose(f);
    for (r = 0; r < reps; ++r) {
        pf_smc_init(&s);
        for (k = 0; k < n; ++k) {
            clock_gettime(CLOCK_MONOTONIC, &a);
            V += pf_smc_step(&s, in + k * rec, in + k * rec + 3, in[k * rec + 9], NULL);
            clock_gettime(CLOCK_MONOTONIC, &b);
            t[r * n + k] = (b.tv_sec - a.tv_sec) * 1e6 + (b.tv_nsec - a.tv_nsec) * 1e-3;
        }
    }
    qsort(t, n * reps, sizeof(double), cmp);
    printf("%.3f %.3f %.3f %ld %.17g\n", t[n * reps / 2], t[(long)(0.99 * n * reps)], t[n * reps - 1], n * reps, V);
    free(in);
    free(t);
    return 0;
}
