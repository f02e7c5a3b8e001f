// The certified braking value V_b(x) of an arm and its gradient, for svmpc's compiled value row
// (arm_rows.cpp): svmpc/safety/braking_value.py's BrakingValueFunction, term by term.
#pragma once
#include <crocoddyl/multibody/states/multibody.hpp>
#include <memory>
#include <string>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include "arm_geometry.hpp"
#include "self_pairs.hpp"

using crocoddyl::StateMultibody;

// V_b(x) of an arm braking every joint at once (svmpc/safety/braking_value.py's _evaluate, term by term):
// min over the sampled braking path of the sphere-obstacle distances less the inter-sample bound, the stop
// positions' joint-range margins and the speed margins; the gradient is the active term's.
class BrakingValue {
 public:
  static constexpr double kMaxSamples = 1e5;  // 1,000 s of braking at the default 0.01 s samples

  BrakingValue(std::shared_ptr<StateMultibody> state, std::shared_ptr<ArmSpheres> spheres,
               std::shared_ptr<SolidObstacles> obstacles, const VectorXd& a_lo, const VectorXd& a_hi,
               const VectorXd& q_lower, const VectorXd& q_upper, const VectorXd& v_max, const MatrixXd& reach,
               double sample_dt, double cylinder_relaxation)
      : model_(state->get_pinocchio()), data_(*model_), spheres_(spheres), obstacles_(obstacles), a_lo_(a_lo),
        a_hi_(a_hi), q_lower_(q_lower), q_upper_(q_upper), v_max_(v_max), reach_(reach), sample_dt_(sample_dt),
        relaxation_(cylinder_relaxation), n_(model_->nq) {
    const long n = n_;
    if (model_->nv != n || a_lo.size() != n || a_hi.size() != n || q_lower.size() != n || q_upper.size() != n ||
        v_max.size() != n || reach.rows() != spheres->size() || reach.cols() != n || spheres->mask.cols() != n)
      throw std::invalid_argument("braking value: bounds (n), reach radii (m, n) and the model must agree");
    if (!(sample_dt > 0.0)) throw std::invalid_argument("braking value: sample_dt must be > 0");
  }
  long state_dim() const { return 2 * n_; }

  // Add the arm's self-collision pairs to the value (their reach radii: rho_i + rho_j, (p, n)).
  void set_self_pairs(std::shared_ptr<SelfPairs> pairs, const MatrixXd& reach) {
    if (!pairs || reach.rows() != pairs->size() || reach.cols() != n_ || pairs->spheres.mask.cols() != n_)
      throw std::invalid_argument("braking value: self pairs and their reach radii (p, n) must agree");
    for (int j : pairs->spheres.joints)
      if (j < 0 || j >= model_->njoints) throw std::invalid_argument("braking value: self pairs name no such joint");
    self_ = pairs;
    self_reach_ = reach;
    self_floor_ = 0.0;
    for (long p = 0; p < pairs->size(); ++p)
      self_floor_ = std::min(self_floor_, -(pairs->spheres.radii[pairs->first[p]] + pairs->spheres.radii[pairs->second[p]]));
  }

  // Lower bounds of each sphere's nearest sphere-obstacle distance over every configuration (m; the Python
  // ArmCollision.obstacle_floors): a state whose stop or speed term is below them skips the obstacle samples.
  void set_obstacle_floors(const VectorXd& floors) {
    if (floors.size() != spheres_->size()) throw std::invalid_argument("braking value: one obstacle floor per sphere");
    floors_ = floors;
  }

  // V_b(x); its gradient into `gradient` (size 2n).
  double evaluate(const VectorRef& x, Eigen::Ref<VectorXd> gradient) {
    const long n = n_, m = spheres_->size(), k = obstacles_->size();
    if (x.size() != 2 * n || !x.allFinite()) throw std::invalid_argument("braking value: state must be 2n finite numbers");
    const VectorXd q = x.head(n), v = x.tail(n);
    VectorXd b(n), ti(n), s(n);
    for (long i = 0; i < n; ++i) {
      b[i] = v[i] > 0.0 ? -a_lo_[i] : a_hi_[i];
      ti[i] = std::abs(v[i]) / b[i];
      s[i] = v[i] > 0.0 ? 1.0 : (v[i] < 0.0 ? -1.0 : 0.0);
    }
    const VectorXd slack = 0.5 * sample_dt_ * (reach_ * v.cwiseAbs());
    const VectorXd self_slack = self_ ? VectorXd(0.5 * sample_dt_ * (self_reach_ * v.cwiseAbs())) : VectorXd();
    double self_value = INFINITY, self_t = 0.0;
    long self_pair = 0;
    const double horizon = ti.maxCoeff();
    const double samples = std::ceil(horizon / sample_dt_ - 1e-12);
    // a diverged iterate (speeds far beyond any limit) would sample for hours: refused, so the solve fails
    // (the controller's fallback takes over) instead of hanging
    if (!(samples <= kMaxSamples))
      throw std::invalid_argument("braking value: the braking path from this state needs more than " +
                                  std::to_string(static_cast<long>(kMaxSamples)) + " samples");
    const long count = static_cast<long>(samples);
    // the stop and speed terms (they do not depend on the samples)
    VectorXd q_stop(n);
    for (long i = 0; i < n; ++i) q_stop[i] = q[i] + v[i] * ti[i] - 0.5 * s[i] * b[i] * ti[i] * ti[i];
    long i_stop = 0, i_speed = 0;
    double stop = INFINITY, speed = INFINITY;
    for (long i = 0; i < 2 * n; ++i) {
      const double margin = i < n ? q_stop[i] - q_lower_[i] : q_upper_[i - n] - q_stop[i - n];
      if (margin < stop) stop = margin, i_stop = i;
    }
    for (long i = 0; i < n; ++i) {
      const double margin = v_max_[i] - std::abs(v[i]);
      if (margin < speed) speed = margin, i_speed = i;
    }
    // the self pairs cannot be the minimum when even -(r_i + r_j) less the largest slack is not below the stop and
    // speed terms (the Python value's shortcut: the same value without sampling them)
    const bool sample_self = self_ && self_floor_ - self_slack.maxCoeff() < std::min(stop, speed);
    // and the obstacles cannot be when every sphere's floor less its slack is above them (the Python value's)
    const bool sample_obstacles = floors_.size() == 0 || (floors_ - slack).minCoeff() <= std::min(stop, speed);
    double best = INFINITY, best_t = 0.0, now = INFINITY;
    long best_sphere = 0;
    for (long sample = 0; sample <= count && (sample_obstacles || sample_self); ++sample) {
      const double t = sample < count ? sample * sample_dt_ : horizon;
      forward(braked(q, v, b, ti, s, t), false);
      for (long sphere = 0; sample_obstacles && sphere < m; ++sphere) {
        double nearest = INFINITY;
        for (long o = 0; o < k; ++o)
          nearest = std::min(nearest, obstacles_->distance(o, centers_[sphere], nullptr) - spheres_->radii[sphere]);
        if (sample == 0) now = std::min(now, nearest);
        const double bounded = nearest - slack[sphere];
        if (bounded < best) best = bounded, best_t = t, best_sphere = sphere;
      }
      if (sample_self) {
        self_->centers(data_.oMi, &self_centers_);
        for (long pair = 0; pair < self_->size(); ++pair) {
          const double bounded = self_->distance(pair, self_centers_) - self_slack[pair];
          if (bounded < self_value) self_value = bounded, self_t = t, self_pair = pair;
        }
      }
    }
    double cyl_value = best + relaxation_;
    bool now_active = false;
    if (relaxation_ > 0.0 && now < cyl_value) cyl_value = now, best_t = 0.0, now_active = true;
    gradient.setZero();
    // the active term: the first smallest of (obstacles, stop, speed, self pairs), as the Python argmin
    if (self_value < cyl_value && self_value < stop && self_value < speed) {
      const VectorXd qt = braked(q, v, b, ti, s, self_t);
      forward(qt, true);
      self_->centers(data_.oMi, &self_centers_);
      self_->distance_derivative(self_pair, self_centers_, data_.J, 1.0, gradient.head(n));
      for (long i = 0; i < n; ++i)
        gradient[n + i] = gradient[i] * std::min(self_t, ti[i]) - 0.5 * sample_dt_ * self_reach_(self_pair, i) * s[i];
      return self_value;
    }
    if (cyl_value <= stop && cyl_value <= speed) {
      const VectorXd qt = braked(q, v, b, ti, s, best_t);
      forward(qt, true);
      // the active pair: the nearest of all pairs now (relaxed), else the best sphere's nearest obstacle
      long row = -1;
      double nearest = INFINITY;
      for (long sphere = now_active ? 0 : best_sphere; sphere < (now_active ? m : best_sphere + 1); ++sphere)
        for (long o = 0; o < k; ++o) {
          const double d = obstacles_->distance(o, centers_[sphere], nullptr) - spheres_->radii[sphere];
          if (d < nearest) nearest = d, row = sphere * k + o;
        }
      const long sphere = row / k;
      Eigen::Vector3d g;
      obstacles_->distance(row % k, centers_[sphere], &g);
      spheres_->distance_derivative(sphere, centers_[sphere], g, data_.J, 1.0, gradient);
      if (!now_active)
        for (long i = 0; i < n; ++i)
          gradient[n + i] = gradient[i] * std::min(best_t, ti[i]) - 0.5 * sample_dt_ * reach_(sphere, i) * s[i];
      return cyl_value;
    }
    if (stop <= speed) {
      const long j = i_stop % n;
      const double sign = i_stop < n ? 1.0 : -1.0;
      gradient[j] = sign;
      gradient[n + j] = sign * ti[j];  // d q_stop / d v = |v| / b = t_i
      return stop;
    }
    gradient[n + i_speed] = -s[i_speed];
    return speed;
  }

 private:
  VectorXd braked(const VectorXd& q, const VectorXd& v, const VectorXd& b, const VectorXd& ti, const VectorXd& s,
                  double t) const {
    VectorXd qt(n_);
    for (long i = 0; i < n_; ++i) {
      const double tau = std::min(t, ti[i]);
      qt[i] = q[i] + v[i] * tau - 0.5 * s[i] * b[i] * tau * tau;
    }
    return qt;
  }
  void forward(const VectorXd& q, bool jacobians) {
    if (jacobians)
      pinocchio::computeJointJacobians(*model_, data_, q);
    else
      pinocchio::forwardKinematics(*model_, data_, q);
    centers_.resize(spheres_->size());
    for (long sphere = 0; sphere < spheres_->size(); ++sphere)
      centers_[sphere] = spheres_->center(sphere, data_.oMi[spheres_->joints[sphere]]);
  }

  std::shared_ptr<pinocchio::Model> model_;
  pinocchio::Data data_;
  std::shared_ptr<ArmSpheres> spheres_;
  std::shared_ptr<SolidObstacles> obstacles_;
  VectorXd a_lo_, a_hi_, q_lower_, q_upper_, v_max_;
  MatrixXd reach_;
  double sample_dt_, relaxation_;
  long n_;
  std::vector<Eigen::Vector3d, Eigen::aligned_allocator<Eigen::Vector3d>> centers_;
  std::shared_ptr<SelfPairs> self_;  // the arm's self-collision pairs (null: obstacles only)
  MatrixXd self_reach_;
  double self_floor_ = 0.0;  // the smallest a self pair's distance can be, -max(r_i + r_j)
  VectorXd floors_;  // per sphere, below every sphere-obstacle distance (empty: always sample the obstacles)
  Centers self_centers_;
};
