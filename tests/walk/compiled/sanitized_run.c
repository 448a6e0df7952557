/* One walk of the driver, built with -fsanitize=address,undefined by test_driver_sanitized.py, on the inputs that
 * test writes: every buffer malloc'ed to its exact size, so a row written out of bounds is caught. Writes info,
 * x_end, the step rows, the sample rows (with their outputs, fastwalk_outputs, after fastwalk_run) and
 * (fastwalk_run_sens) the sensitivity rows, for a comparison with the regular library's. Usage: sanitized_run inputs.bin outputs.bin */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fastwalk_model.h"
#include "fastwalk_layout.h"

static double *rd(FILE *f, long n) {
    double *p = malloc((size_t)n * sizeof(double));
    if (fread(p, sizeof(double), (size_t)n, f) != (size_t)n) { fprintf(stderr, "short input\n"); exit(2); }
    return p;
}

int main(int argc, char **argv) {
    FILE *f = fopen(argv[1], "rb"), *o = fopen(argv[2], "wb");
    double *hdr, *x0, *gains, *dist, *theta, *opt, *sens_opt;
    fastwalk_call c;
    long n_mesh = 0;
    int code, sens;
    memset(&c, 0, sizeof c);
    hdr = rd(f, 6); /* n_steps, cap_samples, cap_table, cap_trace, sens, cap_mesh */
    x0 = rd(f, NX); gains = rd(f, NG); dist = rd(f, (long)hdr[0] * DST_W); theta = rd(f, TH_W); opt = rd(f, N_OPT);
    sens_opt = rd(f, SNO_W);
    c.x0 = x0; c.gains = gains; c.dist = dist; c.theta = theta; c.opt = opt;
    c.n_steps = (int)hdr[0]; c.cap_samples = (int)hdr[1]; c.cap_table = (int)hdr[2]; c.cap_trace = (int)hdr[3];
    sens = (int)hdr[4]; c.cap_mesh = (long)hdr[5];
    c.samples = c.cap_samples ? malloc((size_t)c.cap_samples * SMP_W * sizeof(double)) : NULL;
    c.steps = malloc((size_t)c.n_steps * STP_W * sizeof(double));
    c.cap_scuffs = 16 * c.n_steps + 16;
    c.scuffs = malloc((size_t)c.cap_scuffs * SCF_W * sizeof(double));
    c.counts = calloc(CNT_W, sizeof(int)); c.info = calloc(INF_W, sizeof(double)); c.stats = calloc(STA_W, sizeof(long));
    c.x_end = calloc(NX, sizeof(double));
    c.trace = c.cap_trace ? malloc((size_t)c.cap_trace * TRC_W * sizeof(double)) : NULL;
    c.ref_table = c.cap_table ? malloc((size_t)c.cap_table * NR * sizeof(double)) : NULL;
    if (sens) {
        c.sens_opt = sens_opt;
        c.sens = malloc((size_t)c.n_steps * SNS_W * sizeof(double));
        c.mesh = c.cap_mesh ? malloc((size_t)c.cap_mesh * SNM_W * sizeof(double)) : NULL;
        c.n_mesh = &n_mesh;
        code = fastwalk_run_sens(&c);
    } else {
        code = fastwalk_run(&c);
        if (c.samples && fastwalk_outputs(&c) != c.counts[CNT_SAMPLES]) { fprintf(stderr, "outputs failed\n"); exit(3); }
    }
    printf("status %d detail %g steps %d samples %d scuffs %d trace %d t_end %.17g n_mesh %ld\n", code,
           c.info[INF_DETAIL], c.counts[CNT_STEPS], c.counts[CNT_SAMPLES], c.counts[CNT_SCUFFS], c.counts[CNT_TRACE],
           c.info[INF_T], n_mesh);
    fwrite(c.info, sizeof(double), INF_W, o);
    fwrite(c.x_end, sizeof(double), NX, o);
    fwrite(c.steps, sizeof(double), (size_t)c.counts[CNT_STEPS] * STP_W, o);
    if (c.samples) fwrite(c.samples, sizeof(double), (size_t)c.counts[CNT_SAMPLES] * SMP_W, o);
    if (sens) fwrite(c.sens, sizeof(double), (size_t)c.counts[CNT_STEPS] * SNS_W, o);
    fclose(o);
    free(c.samples); free(c.steps); free(c.scuffs); free(c.counts); free(c.info); free(c.stats); free(c.x_end);
    free(c.trace); free(c.ref_table); free(c.sens); free(c.mesh);
    free(hdr); free(x0); free(gains); free(dist); free(theta); free(opt); free(sens_opt);
    return 0;
}
