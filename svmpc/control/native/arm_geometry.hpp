// The arm's collision geometry for svmpc's compiled rows (arm_rows.cpp): spheres fixed to the links
// of a pinocchio model, and boxes, spheres, capsules, cylinders and planes as rounded boxes in their
// own frames (the fused kernel of svmpc/geometry/arm_collision.py, compared with it to 1e-12 by
// tests/unit/control/test_native_arm_rows.py).
#pragma once
#include <boost/python.hpp>
#include <algorithm>
#include <cmath>
#include <Eigen/Dense>
#include <stdexcept>
#include <vector>

namespace bp = boost::python;
using Eigen::MatrixXd;
using Eigen::VectorXd;
typedef Eigen::Ref<const VectorXd> VectorRef;

namespace svmpc_arm {
const double kAxisEps = 1e-12;  // svmpc.geometry.solid_shapes.AXIS_EPS

inline std::vector<int> int_list(const bp::list& values) {
  std::vector<int> out;
  for (long i = 0; i < bp::len(values); ++i) out.push_back(bp::extract<int>(values[i]));
  return out;
}
}  // namespace svmpc_arm

// Collision spheres fixed to the links of a pinocchio model.
struct ArmSpheres {
  ArmSpheres(const bp::list& joints, const MatrixXd& offsets, const VectorXd& radii, const MatrixXd& mask)
      : joints(svmpc_arm::int_list(joints)), offsets(offsets), radii(radii), mask(mask) {
    const long m = static_cast<long>(this->joints.size());
    if (m < 1 || offsets.rows() != m || offsets.cols() != 3 || radii.size() != m || mask.rows() != m)
      throw std::invalid_argument("spheres: joints, offsets (m, 3), radii (m) and mask (m, nv) must agree");
  }
  long size() const { return static_cast<long>(joints.size()); }

  // Centre of sphere s in the world, from its parent joint's placement (pinocchio's oMi).
  template <typename Placement>
  Eigen::Vector3d center(long s, const Placement& placement) const {
    return placement.rotation() * offsets.row(s).transpose() + placement.translation();
  }

  // out(j) = scale * g . (v_j + w_j x c) for every joint j that moves sphere s (others untouched): the
  // derivative of a distance with gradient g at the sphere's centre c, from the world-frame joint twists J
  // (pinocchio's data.J, 6 x nv, linear part first).
  template <typename Jacobian, typename Out>
  void distance_derivative(long s, const Eigen::Vector3d& c, const Eigen::Vector3d& g, const Jacobian& J,
                           double scale, Out&& out) const {
    for (long j = 0; j < mask.cols(); ++j) {
      if (mask(s, j) == 0.0) continue;
      const Eigen::Vector3d v = J.template block<3, 1>(0, j), w = J.template block<3, 1>(3, j);
      out(j) = scale * g.dot(v + w.cross(c));
    }
  }

  std::vector<int> joints;  // parent joint of each sphere
  MatrixXd offsets;          // centres in their parent joint's frame
  VectorXd radii;
  MatrixXd mask;  // 1 where joint speed i moves sphere s
};

// Boxes, spheres, capsules, cylinders and planes, each a rounded box in its own frame
// (svmpc.geometry.arm_collision.SolidFamily holds the same numbers).
struct SolidObstacles {
  struct Solid {
    EIGEN_MAKE_ALIGNED_OPERATOR_NEW
    Eigen::Matrix3d frame;  // columns: the obstacle's axes
    double origin[3], half[3], signed_half[3];
    bool signed_axis[3];  // a plane's normal: its gradient points out on both sides
    double rounding;
    bool radial;  // a cylinder: (x, y) -> radial distance
  };

  SolidObstacles(const MatrixXd& frames, const MatrixXd& origins, const MatrixXd& halves, const MatrixXd& signed_halves,
                 const VectorXd& rounding, const VectorXd& radial) {
    const long k = frames.rows();
    if (k < 1 || frames.cols() != 9 || origins.rows() != k || origins.cols() != 3 || halves.rows() != k ||
        halves.cols() != 3 || signed_halves.rows() != k || signed_halves.cols() != 3 || rounding.size() != k ||
        radial.size() != k)
      throw std::invalid_argument("obstacles: frames (k, 9), origins, halves, signed halves (k, 3), "
                                  "rounding and radial (k) must agree");
    solids.resize(k);
    for (long o = 0; o < k; ++o) {
      Solid& solid = solids[o];
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) solid.frame(i, j) = frames(o, 3 * i + j);  // row o: R_o row-major
        solid.origin[i] = origins(o, i);
        solid.half[i] = halves(o, i);
        solid.signed_half[i] = signed_halves(o, i);
        solid.signed_axis[i] = std::isfinite(signed_halves(o, i));
      }
      solid.rounding = rounding[o];
      solid.radial = radial[o] != 0.0;
    }
  }
  long size() const { return static_cast<long>(solids.size()); }

  // Move obstacle o to a new origin (R_o^T times its centre) with a new rounding radius: the moving obstacles'
  // rows (svmpc/control/moving_obstacle_rows.py) refresh a mover's position and growth every control period.
  void move(long o, const VectorXd& origin, double rounding) {
    if (o < 0 || o >= size() || origin.size() != 3 || !origin.allFinite() || !(rounding >= 0.0))
      throw std::invalid_argument("obstacles: move needs an obstacle's index, 3 finite numbers and a rounding >= 0");
    for (int i = 0; i < 3; ++i) solids[o].origin[i] = origin[i];
    solids[o].rounding = rounding;
  }

  // Signed distance of point p to obstacle o; its gradient (world axes) into `gradient` when not null.
  double distance(long o, const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    const Solid& solid = solids[o];
    double local[3];
    for (int i = 0; i < 3; ++i) local[i] = solid.frame.col(i).dot(p) - solid.origin[i];  // R^T p - t
    const double xy0 = local[0], xy1 = local[1];
    const double rho = solid.radial ? std::sqrt(xy0 * xy0 + xy1 * xy1) : 0.0;
    if (solid.radial) local[0] = rho;
    double excess[3], positive[3];
    int face = 0;
    for (int i = 0; i < 3; ++i) {
      excess[i] = std::max(std::abs(local[i]) - solid.half[i], local[i] - solid.signed_half[i]);
      positive[i] = std::max(excess[i], 0.0);
      if (excess[i] > excess[face]) face = i;
    }
    const double outside =
        std::sqrt(positive[0] * positive[0] + positive[1] * positive[1] + positive[2] * positive[2]);
    const double result = outside + std::min(excess[face], 0.0) - solid.rounding;
    if (gradient == nullptr) return result;
    const bool rounded = solid.rounding > 0.0;
    const bool inside = outside <= (rounded ? svmpc_arm::kAxisEps : 0.0);
    if (inside && rounded) {  // a sphere's centre or a capsule's segment: the frame's first axis
      *gradient = solid.frame.col(0);
      return result;
    }
    double g[3];
    for (int i = 0; i < 3; ++i) {
      const double magnitude = inside ? (i == face ? 1.0 : 0.0) : positive[i] / outside;
      g[i] = std::copysign(magnitude, solid.signed_axis[i] ? 1.0 : local[i]);
    }
    if (solid.radial && rho > svmpc_arm::kAxisEps) {  // back from (rho, -) to (x, y)
      const double scale = g[0] / rho;
      g[0] = scale * xy0;
      g[1] = scale * xy1;
    }
    *gradient = solid.frame * Eigen::Vector3d(g[0], g[1], g[2]);
    return result;
  }

  std::vector<Solid, Eigen::aligned_allocator<Solid>> solids;
};
