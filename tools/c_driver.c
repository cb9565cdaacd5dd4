/* The test and benchmark driver of `rlpilot export POLICY --c DIR` (tests/test_c_export.py,
 * tools/bench_c.py); not part of the export. Compile it with the exported rlpilot_policy.c:
 *
 *     cc -std=c99 -O2 -Wall -Wextra -Werror -I DIR -o driver tools/c_driver.c DIR/rlpilot_policy.c -lm
 *     ./driver FRAMES OUT [REPEATS]
 *
 * FRAMES holds float64 records: kind (0 reset, 1 step), the measurement's fields, the goal's,
 * then the previous command (written into state.previous before each step, as a flight
 * computer is handed it); OUT gets each step's command (float64). With REPEATS it then runs
 * the whole file that many more times and prints the time per decision. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "rlpilot_policy.h"

#if RLPILOT_N_ACTIONS == 2
#define N_MEAS 4
#define N_GOAL 2
#else
#define N_MEAS 2
#define N_GOAL 1
#endif
#define RECORD (1 + N_MEAS + N_GOAL + RLPILOT_N_ACTIONS)

static rlpilot_command run(const double *rec, long n, FILE *out, long *steps)
{
    rlpilot_state st;
    rlpilot_command prev, cmd = {0};
    rlpilot_measurement m;
    rlpilot_goal g;
    long k;
    for (k = 0; k < n; ++k, rec += RECORD) {
        prev.elevator_rad = rec[1 + N_MEAS + N_GOAL];
#if RLPILOT_N_ACTIONS == 2
        prev.throttle = rec[2 + N_MEAS + N_GOAL];
        m.airspeed_m_s = rec[3];
        m.alpha_rad = rec[4];
        g.airspeed_m_s = rec[6];
        g.theta_rad = rec[5];
#else
        g.theta_rad = rec[3];
#endif
        m.theta_rad = rec[1];
        m.q_rad_s = rec[2];
        if (rec[0] == 0.0) {
            rlpilot_reset(&st, prev);
            continue;
        }
        st.previous = prev;
        cmd = rlpilot_step(&st, &m, &g);
        ++*steps;
        if (out != NULL) {
            double c[RLPILOT_N_ACTIONS];
            c[0] = cmd.elevator_rad;
#if RLPILOT_N_ACTIONS == 2
            c[1] = cmd.throttle;
#endif
            if (fwrite(c, sizeof(double), RLPILOT_N_ACTIONS, out) != RLPILOT_N_ACTIONS)
                exit(3);
        }
    }
    return cmd;
}

int main(int argc, char **argv)
{
    FILE *f;
    double *buf;
    long size, n, steps = 0, r, repeats;
    volatile double sink;
    struct timespec t0, t1;
    if (argc < 3) {
        fprintf(stderr, "usage: driver FRAMES OUT [REPEATS]\n");
        return 2;
    }
    f = fopen(argv[1], "rb");
    if (f == NULL || fseek(f, 0, SEEK_END) != 0 || (size = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0)
        return 2;
    n = size / (long)(RECORD * sizeof(double));
    buf = malloc((size_t)size + 1);
    if (buf == NULL || fread(buf, sizeof(double), (size_t)(n * RECORD), f) != (size_t)(n * RECORD))
        return 2;
    fclose(f);
    f = fopen(argv[2], "wb");
    if (f == NULL)
        return 2;
    sink = run(buf, n, f, &steps).elevator_rad;
    if (fclose(f) != 0)
        return 2;
    repeats = argc > 3 ? atol(argv[3]) : 0;
    if (repeats > 0) {
        steps = 0;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (r = 0; r < repeats; ++r)
            sink = run(buf, n, NULL, &steps).elevator_rad;
        clock_gettime(CLOCK_MONOTONIC, &t1);
        printf("%.4f us per decision over %ld decisions\n",
               ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3 / steps, steps);
    }
    (void)sink;
    free(buf);
    return 0;
}
