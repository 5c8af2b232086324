/* pneuforce benchmark harness: time pf_smc_step of an exported sliding-mode law on recorded inputs.
   Reads binary doubles from argv[1]: per sample the three measurements, the six rod values and the reference.
   Prints the median, p99 and maximum step time [us] over the file's samples, repeated argv[2] times. */
#include "step_timing.h"
#include "pneuforce_smc.h"

int main(int argc, char **argv) {
    pf_smc_state s;
    const int rec = 10;
    double *in, *t, V = 0.0;
    long n, k, r, reps;
    struct timespec a, b;
    if (!(in = pf_start(argc, argv, rec, &n, &reps, &t))) return 2;
    for (r = 0; r < reps; ++r) {
        pf_smc_init(&s);
        for (k = 0; k < n; ++k) {
            clock_gettime(CLOCK_MONOTONIC, &a);
            V += pf_smc_step(&s, in + k * rec, in + k * rec + 3, in[k * rec + 9], NULL);
            clock_gettime(CLOCK_MONOTONIC, &b);
            t[r * n + k] = pf_us(&a, &b);
        }
    }
    pf_report(t, n * reps, V);
    free(in);
    free(t);
    return 0;
}
