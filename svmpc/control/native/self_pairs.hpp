// The arm's self-collision sphere pairs for svmpc's compiled rows (arm_rows.cpp) and braking value
// (braking_value.hpp): svmpc/geometry/self_collision.py's SelfCollision, term by term.  Pair p of spheres
// (i, j): d = |c_i - c_j| - r_i - r_j, derivative u . (d c_i / dq - d c_j / dq), u = (c_i - c_j) / |c_i - c_j|
// (the x axis within kAxisEps of coincident centres).
#pragma once
#include <cmath>
#include <memory>
#include <stdexcept>
#include <vector>

#include "arm_geometry.hpp"

typedef std::vector<Eigen::Vector3d, Eigen::aligned_allocator<Eigen::Vector3d>> Centers;

struct SelfPairs {
  SelfPairs(const bp::list& joints, const MatrixXd& offsets, const VectorXd& radii, const MatrixXd& mask,
            const MatrixXd& pairs)
      : spheres(joints, offsets, radii, mask) {
    const long m = spheres.size();
    if (pairs.rows() < 1 || pairs.cols() != 2) throw std::invalid_argument("self pairs: pairs must be (p, 2)");
    for (long p = 0; p < pairs.rows(); ++p) {
      const long i = static_cast<long>(pairs(p, 0)), j = static_cast<long>(pairs(p, 1));
      if (i < 0 || j < 0 || i >= m || j >= m || i == j || pairs(p, 0) != i || pairs(p, 1) != j)
        throw std::invalid_argument("self pairs: each pair must name two distinct spheres");
      first.push_back(i);
      second.push_back(j);
    }
  }
  long size() const { return static_cast<long>(first.size()); }

  // Every sphere's centre from the joint placements (pinocchio's oMi).
  template <typename Placements>
  void centers(const Placements& oMi, Centers* out) const {
    out->resize(spheres.size());
    for (long s = 0; s < spheres.size(); ++s) (*out)[s] = spheres.center(s, oMi[spheres.joints[s]]);
  }

  double distance(long p, const Centers& c) const {
    const long i = first[p], j = second[p];
    return (c[i] - c[j]).norm() - spheres.radii[i] - spheres.radii[j];
  }

  // out(k) = scale * d distance_p / d q_k for every joint k (out is written in full).
  template <typename Jacobian, typename Out>
  void distance_derivative(long p, const Centers& c, const Jacobian& J, double scale, Out&& out) const {
    const long i = first[p], j = second[p];
    const Eigen::Vector3d difference = c[i] - c[j];
    const double norm = difference.norm();
    const Eigen::Vector3d u = norm <= svmpc_arm::kAxisEps ? Eigen::Vector3d(1.0, 0.0, 0.0) : Eigen::Vector3d(difference / norm);
    for (long k = 0; k < spheres.mask.cols(); ++k) {
      const Eigen::Vector3d v = J.template block<3, 1>(0, k), w = J.template block<3, 1>(3, k);
      const double di = spheres.mask(i, k) == 0.0 ? 0.0 : u.dot(v + w.cross(c[i]));
      const double dj = spheres.mask(j, k) == 0.0 ? 0.0 : u.dot(v + w.cross(c[j]));
      out(k) = scale * (di - dj);
    }
  }

  ArmSpheres spheres;  // the self-collision spheres (the arm's and the base's)
  std::vector<long> first, second;
};
