// The dynamic regressor, one call at a time: armgen's generated C (ARMGEN_REGRESSOR, compiled from
// generated/<robot>/<robot>_regressor.c with armgen's math flags and linked in) against Pinocchio's
// computeJointTorqueRegressor, in one binary and one interleaved measurement (bench/c/bench_timing.h), so the
// two medians come from the same run. bench/regressor.py builds, caches and runs it.
//
// Calls cycle over 256 configurations (inputs_q/qd/qdd.bin, row-major (N, n)); each consumes one output
// entry. The first DUMP configurations' outputs are written to OUT_DIR/{armgen,pinocchio}_regressor.bin for
// the agreement check (row-major (DUMP, n, p) and (DUMP, n, 10 n)).
//
// usage: regressor_bench MODEL INPUT_DIR N SAMPLES SAMPLE_NS DUMP OUT_DIR P
#include <cstdio>
#include <string>
#include <vector>

#include "pinocchio/algorithm/regressor.hpp"
#include "pinocchio/multibody.hpp"

#include "bench_timing.h"
#include "pin_model.hpp"

#ifndef ARMGEN_REGRESSOR
#error "compile with -DARMGEN_REGRESSOR=<robot>_regressor"
#endif

extern "C" void ARMGEN_REGRESSOR(const double *q, const double *qd, const double *qdd, double *Y);

namespace {

constexpr long kCycle = 256;

struct Context {
    const pinocchio::Model *model;
    pinocchio::Data *data;
    int n, p;
    const double *q, *qd, *qdd;
    std::vector<double> y;
    double acc = 0.0;
};

using Vec = Eigen::Map<const Eigen::VectorXd>;

double armgen_runner(long reps, void *ctx)
{
    Context &c = *static_cast<Context *>(ctx);
    double acc = 0.0;
    double t0 = bench_now_ns();
    for (long k = 0; k < reps; ++k) {
        const long i = (k % kCycle) * c.n;
        ARMGEN_REGRESSOR(c.q + i, c.qd + i, c.qdd + i, c.y.data());
        acc += c.y[(size_t)(k % (c.n * c.p))];
    }
    double t1 = bench_now_ns();
    c.acc += acc;
    return t1 - t0;
}

double pinocchio_runner(long reps, void *ctx)
{
    Context &c = *static_cast<Context *>(ctx);
    double acc = 0.0;
    double t0 = bench_now_ns();
    for (long k = 0; k < reps; ++k) {
        const long i = (k % kCycle) * c.n;
        const auto &y = pinocchio::computeJointTorqueRegressor(*c.model, *c.data, Vec(c.q + i, c.n),
                                                               Vec(c.qd + i, c.n), Vec(c.qdd + i, c.n));
        acc += y(k % c.n, k % (10 * c.n));
    }
    double t1 = bench_now_ns();
    c.acc += acc;
    return t1 - t0;
}

}  // namespace

int main(int argc, char **argv)
{
    if (argc != 9) {
        std::fprintf(stderr, "usage: %s MODEL INPUT_DIR N SAMPLES SAMPLE_NS DUMP OUT_DIR P\n", argv[0]);
        return 2;
    }
    pinocchio::FrameIndex tool = 0;
    armgen_bench::Friction friction;
    pinocchio::Model model = armgen_bench::read_model(argv[1], tool, friction);
    pinocchio::Data data(model);
    const std::string dir = argv[2];
    const long N = std::atol(argv[3]);
    const int samples = std::atoi(argv[4]);
    const double sample_ns = std::atof(argv[5]);
    const long dump = std::atol(argv[6]);
    const std::string out_dir = argv[7];
    Context c;
    c.model = &model;
    c.data = &data;
    c.n = model.nv;
    c.p = std::atoi(argv[8]);
    c.q = bench_read_doubles((dir + "/inputs_q.bin").c_str(), (size_t)(N * c.n));
    c.qd = bench_read_doubles((dir + "/inputs_qd.bin").c_str(), (size_t)(N * c.n));
    c.qdd = bench_read_doubles((dir + "/inputs_qdd.bin").c_str(), (size_t)(N * c.n));
    c.y.assign((size_t)(c.n * c.p), 0.0);
    if (dump > kCycle || N < kCycle) {
        std::fprintf(stderr, "need DUMP <= %ld <= N\n", kCycle);
        return 2;
    }
    const int n = c.n, p = c.p;
    std::vector<double> ya((size_t)(dump * n * p)), yp((size_t)(dump * n * 10 * n));
    for (long k = 0; k < dump; ++k) {
        ARMGEN_REGRESSOR(c.q + k * n, c.qd + k * n, c.qdd + k * n, ya.data() + k * n * p);
        const auto &y = pinocchio::computeJointTorqueRegressor(model, data, Vec(c.q + k * n, n),
                                                               Vec(c.qd + k * n, n), Vec(c.qdd + k * n, n));
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> dst(
            yp.data() + k * n * 10 * n, n, 10 * n);
        dst = y;
    }
    bench_write_doubles((out_dir + "/armgen_regressor.bin").c_str(), ya.data(), ya.size());
    bench_write_doubles((out_dir + "/pinocchio_regressor.bin").c_str(), yp.data(), yp.size());
    bench_variant variants[2] = {{"armgen_c/regressor", armgen_runner, &c, 1.0, 0, nullptr},
                                 {"pinocchio_cpp/computeJointTorqueRegressor", pinocchio_runner, &c, 1.0, 0, nullptr}};
    bench_measure(variants, 2, samples, sample_ns);
    char extra[128];
    std::snprintf(extra, sizeof extra, "\"checksum\": %.17g, ", c.acc);
    bench_print_json(stdout, variants, 2, samples, extra);
    return 0;
}
