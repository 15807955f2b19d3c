/* bench experiment: inline, branchless sin/cos for the generated code.
 *
 * Force-included (`-include fast_trig.h`) before armgen's generated <robot>.c
 * in the "inline trig" experiment of `make bench`: it includes <math.h> first
 * (so the generated file's own #include is a no-op) and then redirects sin()
 * and cos() to the functions below. Not part of armgen: it measures what the
 * generator would gain by emitting its trig inline.
 *
 * Method: k = nearest integer to x / (pi/2); r = x - k pi/2 by a two-part
 * Cody-Waite constant (exact product for |k| < 2^20); fdlibm's __kernel_sin /
 * __kernel_cos minimax polynomials on |r| <= pi/4 (< 1 ulp); the quadrant
 * k mod 4 selects and negates by bit operations, without branches (an
 * unpredictable branch per angle costs more than the polynomials). |x| >= 2^19 falls back to
 * libm (a predictable branch; joint angles never get there).
 */
#ifndef BENCH_FAST_TRIG_H
#define BENCH_FAST_TRIG_H

#include <math.h>
#include <stdint.h>
#include <string.h>

static inline double bench_trig_reduce(double x, double *r)
{
    const double inv_pio2 = 6.36619772367581382433e-01;
    const double pio2_1 = 1.57079632673412561417e+00;   /* first 33 bits of pi/2 */
    const double pio2_1t = 6.07710050650619224932e-11;  /* pi/2 - pio2_1 */
    double k = nearbyint(x * inv_pio2);
    *r = (x - k * pio2_1) - k * pio2_1t;
    return k;
}

static inline double bench_kernel_sin(double r)
{
    const double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                 S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                 S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
    double z = r * r;
    return r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
}

static inline double bench_kernel_cos(double r)
{
    const double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                 C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                 C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
    double z = r * r, hz = 0.5 * z, w = 1.0 - hz;
    return w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
}

/* Exact, branch-free select: a if bit is 1 else b; then flip the sign if neg is 1. */
static inline double bench_trig_pick(long bit, long neg, double a, double b)
{
    uint64_t ua, ub, mask = (uint64_t)0 - (uint64_t)(bit & 1);
    memcpy(&ua, &a, sizeof ua);
    memcpy(&ub, &b, sizeof ub);
    uint64_t u = ((ua & mask) | (ub & ~mask)) ^ ((uint64_t)(neg & 1) << 63);
    double r;
    memcpy(&r, &u, sizeof r);
    return r;
}

static inline double bench_sin(double x)
{
    if (!(fabs(x) < 524288.0)) return (sin)(x);
    double r;
    long q = (long)bench_trig_reduce(x, &r);
    return bench_trig_pick(q, q >> 1, bench_kernel_cos(r), bench_kernel_sin(r));
}

static inline double bench_cos(double x)
{
    if (!(fabs(x) < 524288.0)) return (cos)(x);
    double r;
    long q = (long)bench_trig_reduce(x, &r);
    return bench_trig_pick(q, (q + 1) >> 1, bench_kernel_sin(r), bench_kernel_cos(r));
}

#define sin(x) bench_sin(x)
#define cos(x) bench_cos(x)

#endif /* BENCH_FAST_TRIG_H */
