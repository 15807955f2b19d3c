// Pinocchio C++ timings for `make bench` (bench/pinocchio_cpp.py builds and runs this).
//
// The model comes from a text file written by bench/pinocchio_ref.py from the
// pin.Model that tests/references.py builds, so the C++ and Python sides time
// the same model. Inputs are the benchmark's binary float64 files
// (inputs_<role>.bin, row-major (N, n)). Each function named on the command
// line is timed with the same loop as the C harness (bench/c/bench_timing.h):
// calls cycle over 256 configurations, the output's first entry is consumed.
// The first DUMP configurations' outputs are written row-major to
// OUT_DIR/pinocchio_<name>.bin for the agreement checks.
//
// Drive terms, as armgen's functions (and bench/pinocchio_ref.py python_calls) have them: the model file's
// `armature` line (N² J_rotor) goes into model.armature (crba, rnea and aba include it); its `friction` line
// (viscous · q̇, Coulomb +positive for q̇ > 0, −negative for q̇ < 0, 0 at rest) is added to rnea's τ and
// subtracted from τ before aba, inside the timed calls, since armgen's inverse and forward dynamics compute it
// too (a few ns). Models without drives have neither line and time exactly the calls they did before.
//
// usage: pinocchio_bench MODEL INPUT_DIR N SAMPLES SAMPLE_NS DUMP OUT_DIR NAME...
//   NAME: tool_pose jacobian mass_matrix nonlinear_effects gravity_vector
//         inverse_dynamics forward_dynamics
//         inverse_dynamics_derivatives forward_dynamics_derivatives (issue 18: computeRNEADerivatives and
//         computeABADerivatives, with the viscous term's derivative added as armgen's have it; Coulomb's is 0
//         away from q̇ = 0)
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/aba-derivatives.hpp"
#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/kinematics.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/algorithm/rnea-derivatives.hpp"
#include "pinocchio/multibody.hpp"


#include "bench_timing.h"
#include "pin_model.hpp"


using pinocchio::Data;
using pinocchio::Model;
using pinocchio::SE3;

namespace {

using armgen_bench::Friction;
using armgen_bench::read_model;

constexpr long kCycle = 256;  // configurations cycled through by single calls

struct Context {
    const Model *model;
    Data *data;
    pinocchio::FrameIndex tool;
    int n;
    const double *q, *qd, *qdd, *tau;  // (N, n) each
    Eigen::MatrixXd jac;
    const Friction *friction;
    Eigen::VectorXd tau_in;  // τ − friction for aba (allocated once, outside the timed loop)
    Eigen::MatrixXd d0, d1, d2;  // derivative outputs (allocated once)
    double acc = 0.0;
};

using Vec = Eigen::Map<const Eigen::VectorXd>;

inline Vec row(const double *base, long k, int n) { return Vec(base + (k % kCycle) * n, n); }

// tau += sign · friction(q̇), friction as armgen's: viscous · q̇ + positive (q̇ > 0) − negative (q̇ < 0).
inline void add_friction(const Friction &f, const Vec &qd, double sign, Eigen::VectorXd &tau)
{
    for (Eigen::Index i = 0; i < qd.size(); ++i) {
        const double v = qd[i];
        const double coulomb = v > 0.0 ? f.positive[i] : (v < 0.0 ? -f.negative[i] : 0.0);
        tau[i] += sign * (f.viscous[i] * v + coulomb);
    }
}

// One evaluation of `name` at configuration k; writes the result row-major to out if given.
template <int Which>
inline double eval(Context &c, long k, double *out)
{
    const Model &m = *c.model;
    Data &d = *c.data;
    const int n = c.n;
    if constexpr (Which == 0) {  // tool_pose
        pinocchio::forwardKinematics(m, d, row(c.q, k, n));
        const SE3 &T = pinocchio::updateFramePlacement(m, d, c.tool);
        if (out) {
            Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> dst(out);
            dst = T.toHomogeneousMatrix();
        }
        return T.translation()[0];
    } else if constexpr (Which == 1) {  // jacobian
        pinocchio::computeFrameJacobian(m, d, row(c.q, k, n), c.tool, pinocchio::LOCAL_WORLD_ALIGNED, c.jac);
        if (out) {
            Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> dst(out, 6, n);
            dst = c.jac;
        }
        return c.jac(0, 0);
    } else if constexpr (Which == 2) {  // mass_matrix (upper triangle, as Pinocchio computes it)
        pinocchio::crba(m, d, row(c.q, k, n));
        if (out) {
            Eigen::MatrixXd M = d.M;
            M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
            Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> dst(out, n, n);
            dst = M;
        }
        return d.M(0, 0);
    } else if constexpr (Which == 7) {  // inverse_dynamics_derivatives: (dtau_dq, dtau_dqd), row-major
        pinocchio::computeRNEADerivatives(m, d, row(c.q, k, n), row(c.qd, k, n), row(c.qdd, k, n), c.d0, c.d1, c.d2);
        if (c.friction->on) c.d1.diagonal() += c.friction->viscous;
        if (out) {
            Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> a(out, n, n), b(out + n * n, n, n);
            a = c.d0;
            b = c.d1;
        }
        return c.d0(0, 0) + c.d1(0, 0);
    } else if constexpr (Which == 8) {  // forward_dynamics_derivatives: (dqdd_dq, dqdd_dqd, dqdd_dtau = D^-1)
        if (c.friction->on) {
            c.tau_in = row(c.tau, k, n);
            add_friction(*c.friction, row(c.qd, k, n), -1.0, c.tau_in);
            pinocchio::computeABADerivatives(m, d, row(c.q, k, n), row(c.qd, k, n), c.tau_in, c.d0, c.d1, c.d2);
            c.d2.triangularView<Eigen::StrictlyLower>() = c.d2.transpose().triangularView<Eigen::StrictlyLower>();
            c.d1.noalias() -= c.d2 * c.friction->viscous.asDiagonal();  // τ − b q̇ enters through D^-1
        } else {
            pinocchio::computeABADerivatives(m, d, row(c.q, k, n), row(c.qd, k, n), row(c.tau, k, n), c.d0, c.d1, c.d2);
            c.d2.triangularView<Eigen::StrictlyLower>() = c.d2.transpose().triangularView<Eigen::StrictlyLower>();
        }
        if (out) {
            Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> a(out, n, n),
                b(out + n * n, n, n), e(out + 2 * n * n, n, n);
            a = c.d0;
            b = c.d1;
            e = c.d2;
        }
        return c.d0(0, 0) + c.d1(0, 0) + c.d2(0, 0);
    } else {
        const Eigen::VectorXd *r = nullptr;
        if constexpr (Which == 3) {
            r = &pinocchio::nonLinearEffects(m, d, row(c.q, k, n), row(c.qd, k, n));
        } else if constexpr (Which == 4) {
            r = &pinocchio::computeGeneralizedGravity(m, d, row(c.q, k, n));
        } else if constexpr (Which == 5) {
            r = &pinocchio::rnea(m, d, row(c.q, k, n), row(c.qd, k, n), row(c.qdd, k, n));
            if (c.friction->on) add_friction(*c.friction, row(c.qd, k, n), 1.0, d.tau);  // armgen's τ has it
        } else {
            if (c.friction->on) {  // armgen's q̈ = M⁻¹ (τ − friction − h): aba of τ − friction
                c.tau_in = row(c.tau, k, n);
                add_friction(*c.friction, row(c.qd, k, n), -1.0, c.tau_in);
                r = &pinocchio::aba(m, d, row(c.q, k, n), row(c.qd, k, n), c.tau_in);
            } else {
                r = &pinocchio::aba(m, d, row(c.q, k, n), row(c.qd, k, n), row(c.tau, k, n));
            }
        }
        if (out) {
            Eigen::Map<Eigen::VectorXd> dst(out, n);
            dst = *r;
        }
        return (*r)[0];
    }
}

template <int Which>
double runner(long reps, void *ctx)
{
    Context &c = *static_cast<Context *>(ctx);
    double acc = 0.0;
    double t0 = bench_now_ns();
    for (long k = 0; k < reps; ++k) {
        acc += eval<Which>(c, k, nullptr);
    }
    double t1 = bench_now_ns();
    c.acc += acc;
    return t1 - t0;
}

struct Entry {
    const char *name;
    bench_runner run;
    int out_size;  // in units: 0 = 16, 1 = 6n, 2 = n*n, 3 = n, 4 = 2n*n, 5 = 3n*n
    void (*dump)(Context &, long, double *);
};

template <int Which>
void dump(Context &c, long k, double *out) { eval<Which>(c, k, out); }

const Entry kEntries[] = {
    {"tool_pose", runner<0>, 0, dump<0>},
    {"jacobian", runner<1>, 1, dump<1>},
    {"mass_matrix", runner<2>, 2, dump<2>},
    {"nonlinear_effects", runner<3>, 3, dump<3>},
    {"gravity_vector", runner<4>, 3, dump<4>},
    {"inverse_dynamics", runner<5>, 3, dump<5>},
    {"forward_dynamics", runner<6>, 3, dump<6>},
    {"inverse_dynamics_derivatives", runner<7>, 4, dump<7>},
    {"forward_dynamics_derivatives", runner<8>, 5, dump<8>},
};

}  // namespace

int main(int argc, char **argv)
{
    if (argc < 9) {
        std::fprintf(stderr, "usage: %s MODEL INPUT_DIR N SAMPLES SAMPLE_NS DUMP OUT_DIR NAME...\n", argv[0]);
        return 2;
    }
    pinocchio::FrameIndex tool = 0;
    Friction friction;
    Model model = read_model(argv[1], tool, friction);
    Data data(model);
    const std::string dir = argv[2];
    const long N = std::atol(argv[3]);
    const int samples = std::atoi(argv[4]);
    const double sample_ns = std::atof(argv[5]);
    const long dump_count = std::atol(argv[6]);
    const std::string out_dir = argv[7];
    const int n = model.nv;
    Context c;
    c.model = &model;
    c.data = &data;
    c.tool = tool;
    c.n = n;
    std::vector<double *> inputs;
    for (const char *role : {"q", "qd", "qdd", "tau"}) {
        inputs.push_back(bench_read_doubles((dir + "/inputs_" + role + ".bin").c_str(), (size_t)(N * n)));
    }
    c.q = inputs[0];
    c.qd = inputs[1];
    c.qdd = inputs[2];
    c.tau = inputs[3];
    c.jac = Eigen::MatrixXd::Zero(6, n);
    c.friction = &friction;
    c.tau_in = Eigen::VectorXd::Zero(n);
    c.d0 = Eigen::MatrixXd::Zero(n, n);
    c.d1 = Eigen::MatrixXd::Zero(n, n);
    c.d2 = Eigen::MatrixXd::Zero(n, n);
    if (dump_count > kCycle) {
        std::fprintf(stderr, "DUMP must be <= %ld\n", kCycle);
        return 2;
    }

    std::vector<bench_variant> variants;
    std::vector<std::string> names;
    for (int a = 8; a < argc; ++a) {
        const Entry *e = nullptr;
        for (const Entry &x : kEntries)
            if (argv[a] == std::string(x.name)) e = &x;
        if (!e) {
            std::fprintf(stderr, "unknown function %s\n", argv[a]);
            return 2;
        }
        int sizes[] = {16, 6 * n, n * n, n, 2 * n * n, 3 * n * n};
        int size = sizes[e->out_size];
        std::vector<double> out((size_t)(dump_count * size));
        for (long k = 0; k < dump_count; ++k) e->dump(c, k, out.data() + k * size);
        bench_write_doubles((out_dir + "/pinocchio_" + e->name + ".bin").c_str(), out.data(), out.size());
        names.push_back(std::string("pinocchio_cpp/") + e->name);
        variants.push_back(bench_variant{nullptr, e->run, &c, 1.0, 0, nullptr});
    }
    for (size_t i = 0; i < variants.size(); ++i) variants[i].name = names[i].c_str();
    bench_measure(variants.data(), (int)variants.size(), samples, sample_ns);
    char extra[128];
    std::snprintf(extra, sizeof extra, "\"checksum\": %.17g, ", c.acc);
    bench_print_json(stdout, variants.data(), (int)variants.size(), samples, extra);
    return 0;
}
