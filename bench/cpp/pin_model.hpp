// The armgen-pin-model text format (bench/pinocchio_ref.py write_model_text) read into a pinocchio::Model:
// shared by pinocchio_bench.cpp and regressor_bench.cpp, so that both time the model the Python side wrote.
#ifndef ARMGEN_BENCH_PIN_MODEL_HPP
#define ARMGEN_BENCH_PIN_MODEL_HPP

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>

#include "pinocchio/multibody.hpp"

namespace armgen_bench {

using pinocchio::Model;
using pinocchio::SE3;

// Joint friction (viscous [N·m·s/rad], Coulomb for q̇ > 0 and for q̇ < 0 [N·m], per joint).
struct Friction {
    bool on = false;
    Eigen::VectorXd viscous, positive, negative;
};

// Reads `count` numbers into v (resized); exits naming the file and the line's keyword when they are not there.
inline void read_numbers(std::istream &in, Eigen::VectorXd &v, long count, const std::string &path, const char *what)
{
    v.resize(count);
    for (long i = 0; i < count; ++i) in >> v[i];
    if (!in || count == 0) {
        std::cerr << path << ": `" << what << "` needs " << count << " numbers after the joints\n";
        std::exit(2);
    }
}

inline Model read_model(const std::string &path, pinocchio::FrameIndex &tool, Friction &friction)
{
    std::ifstream in(path);
    std::string word;
    int version = 0;
    in >> word >> version;
    if (word != "armgen-pin-model" || version != 1) {
        std::cerr << path << ": not an armgen-pin-model 1 file\n";
        std::exit(2);
    }
    Model model;
    while (in >> word) {
        if (word == "gravity") {
            Eigen::Vector3d g;
            in >> g[0] >> g[1] >> g[2];
            model.gravity = pinocchio::Motion(g, Eigen::Vector3d::Zero());
        } else if (word == "armature") {
            Eigen::VectorXd a;
            read_numbers(in, a, model.nv, path, "armature");
            model.armature = a;
        } else if (word == "friction") {
            Eigen::VectorXd f;
            read_numbers(in, f, 3L * model.nv, path, "friction");
            friction.on = true;
            friction.viscous = f.segment(0, model.nv);
            friction.positive = f.segment(model.nv, model.nv);
            friction.negative = f.segment(2 * model.nv, model.nv);
        } else if (word == "joint" || word == "frame") {
            std::string type, name;
            int parent = 0;
            if (word == "joint") in >> type;
            in >> name >> parent;
            Eigen::Matrix3d R;
            Eigen::Vector3d p;
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) in >> R(r, c);
            in >> p[0] >> p[1] >> p[2];
            SE3 placement(R, p);
            if (word == "frame") {
                tool = model.addFrame(pinocchio::Frame(name, parent, placement, pinocchio::OP_FRAME));
                continue;
            }
            double mass;
            Eigen::Vector3d com;
            Eigen::Matrix3d I;
            in >> mass >> com[0] >> com[1] >> com[2];
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) in >> I(r, c);
            pinocchio::JointIndex jid;
            if (type == "RX") jid = model.addJoint(parent, pinocchio::JointModelRX(), placement, name);
            else if (type == "RY") jid = model.addJoint(parent, pinocchio::JointModelRY(), placement, name);
            else if (type == "RZ") jid = model.addJoint(parent, pinocchio::JointModelRZ(), placement, name);
            else if (type == "PX") jid = model.addJoint(parent, pinocchio::JointModelPX(), placement, name);
            else if (type == "PY") jid = model.addJoint(parent, pinocchio::JointModelPY(), placement, name);
            else if (type == "PZ") jid = model.addJoint(parent, pinocchio::JointModelPZ(), placement, name);
            else {
                std::cerr << path << ": unsupported joint type " << type << "\n";
                std::exit(2);
            }
            model.appendBodyToJoint(jid, pinocchio::Inertia(mass, com, I), SE3::Identity());
        } else {
            std::cerr << path << ": unexpected token " << word << "\n";
            std::exit(2);
        }
    }
    return model;
}

}  // namespace armgen_bench

#endif
