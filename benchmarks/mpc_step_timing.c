/* pneuforce benchmark harness: time pf_mpc_step of an exported MPC on recorded inputs.
   Reads binary doubles from argv[1]: per sample the three measurements and the N + 1 setpoint values.
   Prints the median, p99 and maximum step time [us] over the file's samples, repeated argv[2] times. */
#include "step_timing.h"
#include "pneuforce_mpc.h"

int main(int argc, char **argv) {
    static pf_mpc_state s;
    const int rec = 3 + PF_MPC_N + 1;
    double *in, *t, V = 0.0;
    long n, k, r, reps;
    struct timespec a, b;
    if (!(in = pf_start(argc, argv, rec, &n, &reps, &t))) return 2;
    for (r = 0; r < reps; ++r) {
        if (pf_mpc_init(&s, 1) != 0) return 4;
        for (k = 0; k < n; ++k) {
            clock_gettime(CLOCK_MONOTONIC, &a);
            V += pf_mpc_step(&s, in + k * rec, in + k * rec + 3, NULL, 0, NULL);
            clock_gettime(CLOCK_MONOTONIC, &b);
            t[r * n + k] = pf_us(&a, &b);
        }
        pf_mpc_free(&s);
    }
    pf_report(t, n * reps, V);
    free(in);
    free(t);
    return 0;
}
