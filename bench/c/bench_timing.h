/* Timing helpers shared by the C harness and the Pinocchio C++ harness.
 *
 * A "variant" is one function of one implementation. Its runner executes
 * `reps` calls (or `reps` batch calls) and returns the elapsed wall time in
 * nanoseconds. bench_measure() calibrates `reps` per variant so one sample
 * lasts about `sample_ns`, then takes `samples` rounds; in each round every
 * variant runs one sample, in an order rotated from round to round
 * (interleaved, so slow drifts of a shared machine hit all variants alike).
 * The reported number is the median over rounds of ns per evaluation.
 */
#ifndef BENCH_TIMING_H
#define BENCH_TIMING_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef double (*bench_runner)(long reps, void *ctx);

typedef struct {
    const char *name;      /* shown in the JSON output */
    bench_runner run;
    void *ctx;
    double evals_per_rep;  /* 1 for a single call, N for a batch call */
    long reps;             /* calibrated */
    double *ns;            /* per round: ns per evaluation */
} bench_variant;

static inline double bench_now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

static int bench_cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Quantile (0..1) of n values, by sorting a copy (linear interpolation). */
static double bench_quantile(const double *v, int n, double p)
{
    double *s = (double *)malloc(sizeof(double) * (size_t)n);
    memcpy(s, v, sizeof(double) * (size_t)n);
    qsort(s, (size_t)n, sizeof(double), bench_cmp_double);
    double pos = p * (n - 1);
    int lo = (int)pos;
    int hi = lo + 1 < n ? lo + 1 : lo;
    double r = s[lo] + (pos - lo) * (s[hi] - s[lo]);
    free(s);
    return r;
}

static void bench_measure(bench_variant *v, int nv, int samples, double sample_ns)
{
    for (int i = 0; i < nv; ++i) {
        long reps = 1;
        v[i].run(1, v[i].ctx);  /* warm up: page in code and data */
        for (;;) {
            double t = v[i].run(reps, v[i].ctx);
            if (t >= sample_ns / 4 || reps > (1L << 40)) {
                double scale = sample_ns / (t > 1.0 ? t : 1.0);
                reps = (long)(reps * scale);
                if (reps < 1) reps = 1;
                break;
            }
            reps *= 4;
        }
        v[i].reps = reps;
        v[i].ns = (double *)malloc(sizeof(double) * (size_t)samples);
    }
    for (int s = 0; s < samples; ++s) {
        for (int j = 0; j < nv; ++j) {
            int i = (j + s) % nv;
            double t = v[i].run(v[i].reps, v[i].ctx);
            v[i].ns[s] = t / ((double)v[i].reps * v[i].evals_per_rep);
        }
    }
}

/* One JSON object per variant: median, quartiles, min, reps, samples. */
static void bench_print_json(FILE *f, const bench_variant *v, int nv, int samples, const char *extra)
{
    fprintf(f, "{\"samples\": %d, %s\"variants\": [\n", samples, extra ? extra : "");
    for (int i = 0; i < nv; ++i) {
        fprintf(f, "  {\"name\": \"%s\", \"median_ns\": %.4f, \"q1_ns\": %.4f, \"q3_ns\": %.4f, "
                   "\"min_ns\": %.4f, \"reps\": %ld, \"evals_per_rep\": %.0f}%s\n",
                v[i].name, bench_quantile(v[i].ns, samples, 0.5), bench_quantile(v[i].ns, samples, 0.25),
                bench_quantile(v[i].ns, samples, 0.75), bench_quantile(v[i].ns, samples, 0.0), v[i].reps,
                v[i].evals_per_rep, i + 1 < nv ? "," : "");
    }
    fprintf(f, "]}\n");
}

/* Read `count` doubles from `path` into a new buffer; exits on error. */
static double *bench_read_doubles(const char *path, size_t count)
{
    FILE *f = fopen(path, "rb");
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    double *buf = (double *)malloc(sizeof(double) * (count ? count : 1));
    if (fread(buf, sizeof(double), count, f) != count) {
        fprintf(stderr, "%s: expected %zu doubles\n", path, count);
        exit(2);
    }
    fclose(f);
    return buf;
}

static void bench_write_doubles(const char *path, const double *x, size_t count)
{
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(x, sizeof(double), count, f) != count) { fprintf(stderr, "cannot write %s\n", path); exit(2); }
    fclose(f);
}

#endif /* BENCH_TIMING_H */
