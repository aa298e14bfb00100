// Pinocchio's time for the arm's per-cycle bundle of benches/model.rs (FK, the TCP's
// world-aligned Jacobian, M with both triangles, g, C(q, dq) dq), same URDF, same state; and
// for the whole-body bundle (the base's x, y and yaw as massless joints, the arm mounted on
// them 0.15 m ahead and 0.4 m up, as benches/model.rs builds it), same state.
// Two ways of getting it, each timed: Pinocchio's separate algorithms chained with nothing
// computed twice, and its computeAllTerms. Prints one JSON line per measurement: the median
// and the minimum over batches of the mean time per call, in nanoseconds.
//
// Built and run by benches/pinocchio/run.sh.

#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

namespace pin = pinocchio;

template <typename F>
void measure(const char *name, F f, int batches = 200, int per_batch = 5000) {
  for (int k = 0; k < per_batch * 20; ++k) f();  // warm-up
  std::vector<double> means;
  means.reserve(batches);
  for (int b = 0; b < batches; ++b) {
    auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < per_batch; ++k) f();
    auto t1 = std::chrono::steady_clock::now();
    means.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / per_batch);
  }
  std::sort(means.begin(), means.end());
  std::printf("{\"bench\":\"%s\",\"median_ns\":%.1f,\"min_ns\":%.1f,\"batches\":%d,\"calls_per_batch\":%d}\n", name,
              means[means.size() / 2], means.front(), batches, per_batch);
}

// The bundle on `model` at (q, v), both of Pinocchio's ways: its separate algorithms chained
// with nothing computed twice, and computeAllTerms.
void bundles(const char *what, const pin::Model &model, const Eigen::VectorXd &q, const Eigen::VectorXd &v,
             volatile double &sink) {
  pin::Data data(model);
  const auto tcp = model.getFrameId("panda_hand_tcp");
  const auto last = model.nv - 1;
  pin::Data::Matrix6x jac = pin::Data::Matrix6x::Zero(6, model.nv);
  Eigen::VectorXd coriolis(model.nv);
  const std::string name = std::string("pinocchio ") + what + " bundle: ";
  measure((name + "crba(WORLD) + nonLinearEffects + computeGeneralizedGravity + frame Jacobian").c_str(), [&] {
    pin::crba(model, data, q, pin::Convention::WORLD);  // also places the joints and fills data.J
    data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    pin::nonLinearEffects(model, data, q, v);
    pin::computeGeneralizedGravity(model, data, q);
    coriolis = data.nle - data.g;
    const auto &pose = pin::updateFramePlacement(model, data, tcp);
    pin::getFrameJacobian(model, data, tcp, pin::LOCAL_WORLD_ALIGNED, jac);
    sink = sink + pose.translation()[0] + jac(0, 0) + coriolis[0] + data.M(last, 0);
  });
  measure((name + "computeAllTerms + frame Jacobian").c_str(), [&] {
    pin::computeAllTerms(model, data, q, v);
    data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    coriolis = data.nle - data.g;
    const auto &pose = pin::updateFramePlacement(model, data, tcp);
    pin::getFrameJacobian(model, data, tcp, pin::LOCAL_WORLD_ALIGNED, jac);
    sink = sink + pose.translation()[0] + jac(0, 0) + coriolis[0] + data.M(last, 0);
  });
}

int main(int argc, char **argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s PANDA_URDF\n", argv[0]);
    return 2;
  }
  pin::Model model;
  pin::urdf::buildModel(argv[1], model);
  model.gravity.linear() << 0.0, 0.0, -9.80665;
  pin::Data data(model);
  Eigen::VectorXd q(7), v(7);
  q << 0.3, -0.7, 0.2, -2.0, 0.4, 1.8, -0.6;
  v << 0.5, -0.4, 0.3, 0.6, -0.7, 0.8, -0.9;
  const Eigen::VectorXd zeros = Eigen::VectorXd::Zero(model.nv);
  volatile double sink = 0.0;

  bundles("arm", model, q, v, sink);
  {
    pin::Model base;
    const auto jx = base.addJoint(0, pin::JointModelPX(), pin::SE3::Identity(), "base_x");
    const auto jy = base.addJoint(jx, pin::JointModelPY(), pin::SE3::Identity(), "base_y");
    const auto jyaw = base.addJoint(jy, pin::JointModelRZ(), pin::SE3::Identity(), "base_yaw");
    const auto mount = base.addFrame(
        pin::Frame("mount", jyaw, 0, pin::SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.15, 0.0, 0.4)),
                   pin::OP_FRAME));
    pin::Model whole = pin::appendModel(base, model, mount, pin::SE3::Identity());
    whole.gravity.linear() << 0.0, 0.0, -9.80665;
    Eigen::VectorXd wq(10), wv(10);
    wq << 1.0, -0.5, 0.3, q;
    wv << 0.4, 0.2, -0.3, v;
    bundles("whole-body", whole, wq, wv, sink);
  }
  measure("pinocchio arm forwardKinematics", [&] {
    pin::forwardKinematics(model, data, q);
    sink = sink + data.oMi[7].translation()[0];
  });
  measure("pinocchio arm crba (LOCAL)", [&] {
    pin::crba(model, data, q);
    sink = sink + data.M(0, 0);
  });
  measure("pinocchio arm rnea", [&] {
    pin::rnea(model, data, q, v, zeros);
    sink = sink + data.tau[0];
  });
  measure("pinocchio arm crba (WORLD)", [&] {
    pin::crba(model, data, q, pin::Convention::WORLD);
    sink = sink + data.M(0, 0);
  });
  measure("pinocchio arm nonLinearEffects", [&] {
    pin::nonLinearEffects(model, data, q, v);
    sink = sink + data.nle[0];
  });
  measure("pinocchio arm computeGeneralizedGravity", [&] {
    pin::computeGeneralizedGravity(model, data, q);
    sink = sink + data.g[0];
  });
  measure("pinocchio arm computeCoriolisMatrix", [&] {
    pin::computeCoriolisMatrix(model, data, q, v);
    sink = sink + data.C(0, 1);
  });
  return 0;
}
