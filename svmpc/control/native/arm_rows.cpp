// svmpc's compiled constraint rows of a fixed-base arm: Crocoddyl residuals with no Python per call.
//
// * ScaledResidual: s * r(x, u) for any Crocoddyl residual (row scaling for CSQP's conditioning);
// * SphereObstacleResidual: the K smallest sphere-obstacle signed distances, ascending, and their
//   Jacobians (svmpc/geometry/arm_collision.py's fused kernel: boxes, spheres, capsules, cylinders
//   and planes as rounded boxes in their own frames);
// * StepEndAccelerationResidual: ABA(q1, v1, u) after the node's Euler step under the held torque u
//   (svmpc/control/arm_problem.py's StepEndAcceleration);
// * BrakingValue and BrakingValueResidual: the certified braking value V_b(x) and its gradient
//   (svmpc/safety/braking_value.py's BrakingValueFunction, term by term) as the terminal value row.
//
// The sphere rows read the joint placements and world Jacobians that the differential action
// model's own pinocchio pass leaves in the shared data (as Crocoddyl's frame residuals do): calc
// after ABA + updateGlobalPlacements, calcDiff after computeABADerivatives (or computeAllTerms on
// the terminal node).  Built at run time by svmpc/control/native_build.py.
#include <boost/python.hpp>
#include <algorithm>
#include <cmath>
#include <crocoddyl/core/residual-base.hpp>
#include <crocoddyl/multibody/data/multibody.hpp>
#include <crocoddyl/multibody/states/multibody.hpp>
#include <memory>
#include <numeric>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <stdexcept>
#include <vector>

namespace bp = boost::python;
using crocoddyl::DataCollectorAbstract;
using crocoddyl::ResidualDataAbstract;
using crocoddyl::ResidualModelAbstract;
using crocoddyl::StateMultibody;
using Eigen::MatrixXd;
using Eigen::VectorXd;
typedef Eigen::Ref<const VectorXd> VectorRef;

namespace {
const double kAxisEps = 1e-12;  // svmpc.geometry.solid_shapes.AXIS_EPS

std::vector<int> int_list(const bp::list& values) {
  std::vector<int> out;
  for (long i = 0; i < bp::len(values); ++i) out.push_back(bp::extract<int>(values[i]));
  return out;
}

pinocchio::Data* shared_pinocchio(DataCollectorAbstract* collector) {
  crocoddyl::DataCollectorMultibody* d = dynamic_cast<crocoddyl::DataCollectorMultibody*>(collector);
  if (d == nullptr) throw std::invalid_argument("the sphere rows need a multibody action model's data");
  return d->pinocchio;
}
}  // namespace

// Collision spheres fixed to the links of a pinocchio model.
struct ArmSpheres {
  ArmSpheres(const bp::list& joints, const MatrixXd& offsets, const VectorXd& radii, const MatrixXd& mask)
      : joints(int_list(joints)), offsets(offsets), radii(radii), mask(mask) {
    const long m = static_cast<long>(this->joints.size());
    if (m < 1 || offsets.rows() != m || offsets.cols() != 3 || radii.size() != m || mask.rows() != m)
      throw std::invalid_argument("spheres: joints, offsets (m, 3), radii (m) and mask (m, nv) must agree");
  }
  long size() const { return static_cast<long>(joints.size()); }
  std::vector<int> joints;  // parent joint of each sphere
  MatrixXd offsets;          // centres in their parent joint's frame
  VectorXd radii;
  MatrixXd mask;  // 1 where joint speed i moves sphere s
};

// Boxes, spheres, capsules, cylinders and planes, each a rounded box in its own frame
// (svmpc.geometry.arm_collision._SolidFamily holds the same numbers).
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
    const bool inside = outside <= (rounded ? kAxisEps : 0.0);
    if (inside && rounded) {  // a sphere's centre or a capsule's segment: the frame's first axis
      *gradient = solid.frame.col(0);
      return result;
    }
    double g[3];
    for (int i = 0; i < 3; ++i) {
      const double magnitude = inside ? (i == face ? 1.0 : 0.0) : positive[i] / outside;
      g[i] = std::copysign(magnitude, solid.signed_axis[i] ? 1.0 : local[i]);
    }
    if (solid.radial && rho > kAxisEps) {  // back from (rho, -) to (x, y)
      const double scale = g[0] / rho;
      g[0] = scale * xy0;
      g[1] = scale * xy1;
    }
    *gradient = solid.frame * Eigen::Vector3d(g[0], g[1], g[2]);
    return result;
  }

  std::vector<Solid, Eigen::aligned_allocator<Solid>> solids;
};

// r = the `rows` smallest d_o(c_s(q)) - r_s over all sphere-obstacle pairs, ascending (ties by pair
// index, sphere-major: pair s * k + o), times `scale`; every pair in pair order when rows >= pairs.
template <typename Scalar>
struct SphereObstacleDataTpl;

template <typename Scalar>
class SphereObstacleResidualTpl : public crocoddyl::ResidualModelAbstractTpl<Scalar> {
 public:
  typedef crocoddyl::ResidualModelAbstractTpl<Scalar> Base;
  typedef SphereObstacleDataTpl<Scalar> Data;

  SphereObstacleResidualTpl(std::shared_ptr<StateMultibody> state, std::size_t nu,
                            std::shared_ptr<ArmSpheres> spheres, std::shared_ptr<SolidObstacles> obstacles,
                            std::size_t rows, double scale)
      : Base(state, clamp_rows(rows, spheres, obstacles), nu, true, false, false),
        spheres_(spheres),
        obstacles_(obstacles),
        scale_(scale),
        nq_(state->get_nq()) {
    if (spheres_->mask.cols() != static_cast<long>(state->get_nv()))
      throw std::invalid_argument("spheres: the mask's columns differ from the model's joint speeds");
    for (int j : spheres_->joints)
      if (j < 0 || j >= state->get_pinocchio()->njoints) throw std::invalid_argument("spheres: no such joint");
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef&, const VectorRef&) override {
    Data* d = static_cast<Data*>(data.get());
    select(d);
    for (long i = 0; i < static_cast<long>(this->nr_); ++i) d->r[i] = scale_ * d->distances[d->order[i]];
  }
  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    calc(data, x, this->unone_);
  }

  // (Crocoddyl's contract: calcDiff follows calc at the same point, so calc's centres and order stand)
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef&, const VectorRef&) override {
    Data* d = static_cast<Data*>(data.get());
    const pinocchio::Data& pin = *d->pinocchio;
    const long k = obstacles_->size(), nv = static_cast<long>(this->state_->get_nv());
    d->Rx.setZero();
    for (long i = 0; i < static_cast<long>(this->nr_); ++i) {
      const long pair = d->order[i], s = pair / k, o = pair % k;
      const Eigen::Vector3d& c = d->centers[s];
      Eigen::Vector3d g;
      obstacles_->distance(o, c, &g);
      // the centre's velocity per joint speed: v_j + w_j x c (world-frame joint twists), masked
      for (long j = 0; j < nv; ++j) {
        if (spheres_->mask(s, j) == 0.0) continue;
        const Eigen::Vector3d v = pin.J.template block<3, 1>(0, j);
        const Eigen::Vector3d w = pin.J.template block<3, 1>(3, j);
        d->Rx(i, j) = scale_ * g.dot(v + w.cross(c));
      }
    }
  }
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    calcDiff(data, x, this->unone_);
  }

  std::shared_ptr<ResidualDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<Data>(Eigen::aligned_allocator<Data>(), this, collector);
  }

  std::shared_ptr<ArmSpheres> spheres() const { return spheres_; }
  std::shared_ptr<SolidObstacles> obstacles() const { return obstacles_; }
  long pairs() const { return spheres_->size() * obstacles_->size(); }

 private:
  static std::size_t clamp_rows(std::size_t rows, const std::shared_ptr<ArmSpheres>& spheres,
                                const std::shared_ptr<SolidObstacles>& obstacles) {
    if (!spheres || !obstacles) throw std::invalid_argument("sphere rows need spheres and obstacles");
    const std::size_t pairs = static_cast<std::size_t>(spheres->size() * obstacles->size());
    return std::max<std::size_t>(1, std::min(rows, pairs));
  }

  // Centres from the shared joint placements, every pair's distance, and the nearest pairs' order.
  void select(Data* d) const {
    const pinocchio::Data& pin = *d->pinocchio;
    const long m = spheres_->size(), k = obstacles_->size();
    for (long s = 0; s < m; ++s) {
      const pinocchio::SE3& placement = pin.oMi[spheres_->joints[s]];
      d->centers[s] = placement.rotation() * spheres_->offsets.row(s).transpose() + placement.translation();
      for (long o = 0; o < k; ++o)
        d->distances[s * k + o] = obstacles_->distance(o, d->centers[s], nullptr) - spheres_->radii[s];
    }
    std::iota(d->order.begin(), d->order.end(), 0L);
    if (static_cast<long>(this->nr_) == m * k) return;  // every pair: in pair order
    // ascending, ties by pair index, NaN last (a strict weak order even on a diverged iterate)
    const std::vector<double>& distances = d->distances;
    std::partial_sort(d->order.begin(), d->order.begin() + this->nr_, d->order.end(), [&distances](long a, long b) {
      const double da = std::isnan(distances[a]) ? INFINITY : distances[a];
      const double db = std::isnan(distances[b]) ? INFINITY : distances[b];
      return da < db || (da == db && a < b);
    });
  }

  std::shared_ptr<ArmSpheres> spheres_;
  std::shared_ptr<SolidObstacles> obstacles_;
  double scale_;
  std::size_t nq_;
};

template <typename Scalar>
struct SphereObstacleDataTpl : public crocoddyl::ResidualDataAbstractTpl<Scalar> {
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  typedef crocoddyl::ResidualDataAbstractTpl<Scalar> Base;
  template <template <typename> class Model>
  SphereObstacleDataTpl(Model<Scalar>* const model, DataCollectorAbstract* const collector)
      : Base(model, collector),
        pinocchio(shared_pinocchio(collector)),
        centers(model->spheres()->size()),
        distances(model->pairs()),
        order(model->pairs()) {}
  pinocchio::Data* pinocchio;
  std::vector<Eigen::Vector3d, Eigen::aligned_allocator<Eigen::Vector3d>> centers;
  std::vector<double> distances;
  std::vector<long> order;
};

// r = scale * ABA(q1, v1, u): the acceleration at the end of the node's Euler step under the held torque
// (v1 = v + dt a0, q1 = q + dt v1, a0 = ABA(q, v, u)); derivatives chain ABA's at both ends.
template <typename Scalar>
struct StepEndAccelerationDataTpl;

template <typename Scalar>
class StepEndAccelerationResidualTpl : public crocoddyl::ResidualModelAbstractTpl<Scalar> {
 public:
  typedef crocoddyl::ResidualModelAbstractTpl<Scalar> Base;
  typedef StepEndAccelerationDataTpl<Scalar> Data;

  StepEndAccelerationResidualTpl(std::shared_ptr<StateMultibody> state, std::size_t nu, double dt,
                                 const VectorXd& scale)
      : Base(state, state->get_nv(), nu, true, true, true), model_(state->get_pinocchio()), dt_(dt), scale_(scale) {
    if (state->get_nq() != state->get_nv() || nu != state->get_nv())
      throw std::invalid_argument("step-end acceleration rows need nq == nv == nu (a fully actuated arm)");
    if (scale_.size() != static_cast<long>(state->get_nv()))
      throw std::invalid_argument("step-end acceleration rows: one scale per joint");
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x, const VectorRef& u) override {
    Data* d = static_cast<Data*>(data.get());
    const long n = static_cast<long>(this->nr_);
    // (Ref arguments: the instantiation libpinocchio_default ships, not a new one compiled here)
    const VectorXd a0 = pinocchio::aba(*model_, d->start, VectorRef(x.head(n)), VectorRef(x.tail(n)), u,
                                       pinocchio::Convention::LOCAL);
    d->v1 = x.tail(n) + dt_ * a0;
    d->q1 = x.head(n) + dt_ * d->v1;
    d->r = scale_.cwiseProduct(
        pinocchio::aba(*model_, d->end, VectorRef(d->q1), VectorRef(d->v1), u, pinocchio::Convention::LOCAL));
  }
  void calc(const std::shared_ptr<ResidualDataAbstract>&, const VectorRef&) override {
    throw std::invalid_argument("step-end acceleration rows need a control");
  }

  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x,
                const VectorRef& u) override {
    Data* d = static_cast<Data*>(data.get());
    const long n = static_cast<long>(this->nr_);
    pinocchio::computeABADerivatives(*model_, d->start, x.head(n), x.tail(n), u);
    d->start.Minv.template triangularView<Eigen::StrictlyLower>() =
        d->start.Minv.transpose().template triangularView<Eigen::StrictlyLower>();
    d->v1 = x.tail(n) + dt_ * d->start.ddq;
    d->q1 = x.head(n) + dt_ * d->v1;
    pinocchio::computeABADerivatives(*model_, d->end, d->q1, d->v1, u);
    d->end.Minv.template triangularView<Eigen::StrictlyLower>() =
        d->end.Minv.transpose().template triangularView<Eigen::StrictlyLower>();
    const MatrixXd eye = MatrixXd::Identity(n, n);
    const MatrixXd v1_q = dt_ * d->start.ddq_dq, v1_v = eye + dt_ * d->start.ddq_dv, v1_u = dt_ * d->start.Minv;
    const MatrixXd q1_q = eye + dt_ * v1_q, q1_v = dt_ * v1_v, q1_u = dt_ * v1_u;
    const MatrixXd& a1_q = d->end.ddq_dq;
    const MatrixXd& a1_v = d->end.ddq_dv;
    d->Rx.leftCols(n).noalias() = a1_q * q1_q + a1_v * v1_q;
    d->Rx.rightCols(n).noalias() = a1_q * q1_v + a1_v * v1_v;
    d->Ru.noalias() = a1_q * q1_u + a1_v * v1_u;
    d->Ru += d->end.Minv;
    d->Rx = scale_.asDiagonal() * d->Rx;
    d->Ru = scale_.asDiagonal() * d->Ru;
  }
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>&, const VectorRef&) override {
    throw std::invalid_argument("step-end acceleration rows need a control");
  }

  std::shared_ptr<ResidualDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<Data>(Eigen::aligned_allocator<Data>(), this, collector);
  }
  const pinocchio::Model& pinocchio_model() const { return *model_; }

 private:
  std::shared_ptr<pinocchio::Model> model_;
  double dt_;
  VectorXd scale_;
};

template <typename Scalar>
struct StepEndAccelerationDataTpl : public crocoddyl::ResidualDataAbstractTpl<Scalar> {
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  typedef crocoddyl::ResidualDataAbstractTpl<Scalar> Base;
  template <template <typename> class Model>
  StepEndAccelerationDataTpl(Model<Scalar>* const model, DataCollectorAbstract* const collector)
      : Base(model, collector),
        start(model->pinocchio_model()),
        end(model->pinocchio_model()),
        q1(model->get_nr()),
        v1(model->get_nr()) {}
  pinocchio::Data start, end;
  VectorXd q1, v1;
};

// r = scale * inner(x, u) for any residual (the inner data shares the node's collector).
template <typename Scalar>
struct ScaledDataTpl;

template <typename Scalar>
class ScaledResidualTpl : public crocoddyl::ResidualModelAbstractTpl<Scalar> {
 public:
  typedef crocoddyl::ResidualModelAbstractTpl<Scalar> Base;
  typedef ScaledDataTpl<Scalar> Data;

  ScaledResidualTpl(std::shared_ptr<ResidualModelAbstract> inner, const VectorXd& scale)
      : Base(checked(inner)->get_state(), inner->get_nr(), inner->get_nu(), inner->get_q_dependent(),
             inner->get_v_dependent(), inner->get_u_dependent()),
        inner_(inner),
        scale_(scale) {
    if (scale_.size() != static_cast<long>(inner->get_nr()))
      throw std::invalid_argument("scaled rows: one scale per row of the inner residual");
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x, const VectorRef& u) override {
    Data* d = static_cast<Data*>(data.get());
    inner_->calc(d->inner, x, u);
    d->r = scale_.cwiseProduct(d->inner->r);
  }
  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    Data* d = static_cast<Data*>(data.get());
    inner_->calc(d->inner, x);
    d->r = scale_.cwiseProduct(d->inner->r);
  }
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x,
                const VectorRef& u) override {
    Data* d = static_cast<Data*>(data.get());
    inner_->calcDiff(d->inner, x, u);
    d->Rx = scale_.asDiagonal() * d->inner->Rx;
    d->Ru = scale_.asDiagonal() * d->inner->Ru;
  }
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    Data* d = static_cast<Data*>(data.get());
    inner_->calcDiff(d->inner, x);
    d->Rx = scale_.asDiagonal() * d->inner->Rx;
    d->Ru.setZero();
  }

  std::shared_ptr<ResidualDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<Data>(Eigen::aligned_allocator<Data>(), this, collector);
  }
  const std::shared_ptr<ResidualModelAbstract>& inner() const { return inner_; }
  const VectorXd& scale() const { return scale_; }

 private:
  static const std::shared_ptr<ResidualModelAbstract>& checked(const std::shared_ptr<ResidualModelAbstract>& inner) {
    if (!inner) throw std::invalid_argument("scaled rows need an inner residual");
    return inner;
  }
  std::shared_ptr<ResidualModelAbstract> inner_;
  VectorXd scale_;
};

template <typename Scalar>
struct ScaledDataTpl : public crocoddyl::ResidualDataAbstractTpl<Scalar> {
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  typedef crocoddyl::ResidualDataAbstractTpl<Scalar> Base;
  template <template <typename> class Model>
  ScaledDataTpl(Model<Scalar>* const model, DataCollectorAbstract* const collector)
      : Base(model, collector), inner(model->inner()->createData(collector)) {}
  std::shared_ptr<ResidualDataAbstract> inner;
};

// V_b(x) of an arm braking every joint at once (svmpc/safety/braking_value.py's _evaluate, term by term):
// min over the sampled braking path of the sphere-obstacle distances less the inter-sample bound, the stop
// positions' joint-range margins and the speed margins; the gradient is the active term's.
class BrakingValue {
 public:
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
    const double horizon = ti.maxCoeff();
    const long count = static_cast<long>(std::ceil(horizon / sample_dt_ - 1e-12));
    double best = INFINITY, best_t = 0.0, now = INFINITY;
    long best_sphere = 0;
    for (long sample = 0; sample <= count; ++sample) {
      const double t = sample < count ? sample * sample_dt_ : horizon;
      forward(braked(q, v, b, ti, s, t), false);
      for (long sphere = 0; sphere < m; ++sphere) {
        double nearest = INFINITY;
        for (long o = 0; o < k; ++o)
          nearest = std::min(nearest, obstacles_->distance(o, centers_[sphere], nullptr) - spheres_->radii[sphere]);
        if (sample == 0) now = std::min(now, nearest);
        const double bounded = nearest - slack[sphere];
        if (bounded < best) best = bounded, best_t = t, best_sphere = sphere;
      }
    }
    double cyl_value = best + relaxation_;
    bool now_active = false;
    if (relaxation_ > 0.0 && now < cyl_value) cyl_value = now, best_t = 0.0, now_active = true;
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
    gradient.setZero();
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
      for (long j = 0; j < n; ++j) {
        if (spheres_->mask(sphere, j) == 0.0) continue;
        const Eigen::Vector3d vj = data_.J.block<3, 1>(0, j), wj = data_.J.block<3, 1>(3, j);
        gradient[j] = g.dot(vj + wj.cross(centers_[sphere]));
      }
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

  bp::tuple value_and_gradient(const VectorXd& x) {
    VectorXd gradient(2 * n_);
    const double value = evaluate(x, gradient);
    return bp::make_tuple(value, gradient);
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
    for (long sphere = 0; sphere < spheres_->size(); ++sphere) {
      const pinocchio::SE3& placement = data_.oMi[spheres_->joints[sphere]];
      centers_[sphere] = placement.rotation() * spheres_->offsets.row(sphere).transpose() + placement.translation();
    }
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
};

// r = scale * V_b(x) (1 row), on the terminal node; V_b is evaluated once per point (calc, then calcDiff).
template <typename Scalar>
struct BrakingValueDataTpl;

template <typename Scalar>
class BrakingValueResidualTpl : public crocoddyl::ResidualModelAbstractTpl<Scalar> {
 public:
  typedef crocoddyl::ResidualModelAbstractTpl<Scalar> Base;
  typedef BrakingValueDataTpl<Scalar> Data;

  BrakingValueResidualTpl(std::shared_ptr<StateMultibody> state, std::size_t nu, std::shared_ptr<BrakingValue> value,
                          double scale)
      : Base(state, 1, nu, true, true, false), value_(value), scale_(scale) {
    if (!value_ || value_->state_dim() != static_cast<long>(state->get_nx()))
      throw std::invalid_argument("braking value row: the value's state differs from the model's");
  }
  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x, const VectorRef&) override {
    Data* d = static_cast<Data*>(data.get());
    update(d, x);
    d->r[0] = scale_ * d->value;
  }
  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    calc(data, x, this->unone_);
  }
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x, const VectorRef&) override {
    Data* d = static_cast<Data*>(data.get());
    update(d, x);
    d->Rx.row(0) = scale_ * d->gradient.transpose();
  }
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    calcDiff(data, x, this->unone_);
  }
  std::shared_ptr<ResidualDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<Data>(Eigen::aligned_allocator<Data>(), this, collector);
  }

 private:
  void update(Data* d, const VectorRef& x) const {
    if (d->computed && d->at == x) return;
    d->value = value_->evaluate(x, d->gradient);
    d->at = x;
    d->computed = true;
  }
  std::shared_ptr<BrakingValue> value_;
  double scale_;
};

template <typename Scalar>
struct BrakingValueDataTpl : public crocoddyl::ResidualDataAbstractTpl<Scalar> {
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  typedef crocoddyl::ResidualDataAbstractTpl<Scalar> Base;
  template <template <typename> class Model>
  BrakingValueDataTpl(Model<Scalar>* const model, DataCollectorAbstract* const collector)
      : Base(model, collector), at(model->get_state()->get_nx()), gradient(model->get_state()->get_nx()) {
    gradient.setZero();
  }
  bool computed = false;
  VectorXd at, gradient;
  double value = 0.0;
};

typedef SphereObstacleResidualTpl<double> SphereObstacleResidual;
typedef StepEndAccelerationResidualTpl<double> StepEndAccelerationResidual;
typedef ScaledResidualTpl<double> ScaledResidual;
typedef BrakingValueResidualTpl<double> BrakingValueResidual;

// Python-facing evaluation of one residual on its own (tests): (r, Rx, Ru) at (x, u) in a fresh
// multibody collector whose pinocchio data is brought up to date the way the action model does.
bp::tuple evaluate_residual(std::shared_ptr<ResidualModelAbstract> residual, const VectorXd& x, const VectorXd& u) {
  std::shared_ptr<StateMultibody> state = std::dynamic_pointer_cast<StateMultibody>(residual->get_state());
  if (!state) throw std::invalid_argument("evaluate_residual needs a multibody state");
  const pinocchio::Model& model = *state->get_pinocchio();
  pinocchio::Data pin(model);
  crocoddyl::DataCollectorMultibody collector(&pin);
  std::shared_ptr<ResidualDataAbstract> data = residual->createData(&collector);
  const long nq = model.nq;
  if (x.size() != static_cast<long>(state->get_nx()) || u.size() != static_cast<long>(residual->get_nu()))
    throw std::invalid_argument("x or u has the wrong size");
  pinocchio::computeJointJacobians(model, pin, x.head(nq));
  residual->calc(data, x, u);
  residual->calcDiff(data, x, u);
  return bp::make_tuple(VectorXd(data->r), MatrixXd(data->Rx), MatrixXd(data->Ru));
}

BOOST_PYTHON_MODULE(svmpc_arm_rows) {
  bp::class_<ArmSpheres, std::shared_ptr<ArmSpheres>, boost::noncopyable>(
      "ArmSpheres", bp::init<bp::list, MatrixXd, VectorXd, MatrixXd>(
                        (bp::arg("joints"), bp::arg("offsets"), bp::arg("radii"), bp::arg("mask"))))
      .add_property("size", &ArmSpheres::size);
  bp::class_<SolidObstacles, std::shared_ptr<SolidObstacles>, boost::noncopyable>(
      "SolidObstacles", bp::init<MatrixXd, MatrixXd, MatrixXd, MatrixXd, VectorXd, VectorXd>(
                            (bp::arg("frames"), bp::arg("origins"), bp::arg("halves"), bp::arg("signed_halves"),
                             bp::arg("rounding"), bp::arg("radial"))))
      .add_property("size", &SolidObstacles::size);
  bp::class_<SphereObstacleResidual, bp::bases<ResidualModelAbstract>, std::shared_ptr<SphereObstacleResidual>,
             boost::noncopyable>(
      "SphereObstacleResidual",
      bp::init<std::shared_ptr<StateMultibody>, std::size_t, std::shared_ptr<ArmSpheres>,
               std::shared_ptr<SolidObstacles>, std::size_t, double>(
          (bp::arg("state"), bp::arg("nu"), bp::arg("spheres"), bp::arg("obstacles"), bp::arg("rows"),
           bp::arg("scale"))))
      .add_property("pairs", &SphereObstacleResidual::pairs);
  bp::class_<StepEndAccelerationResidual, bp::bases<ResidualModelAbstract>,
             std::shared_ptr<StepEndAccelerationResidual>, boost::noncopyable>(
      "StepEndAccelerationResidual",
      bp::init<std::shared_ptr<StateMultibody>, std::size_t, double, VectorXd>(
          (bp::arg("state"), bp::arg("nu"), bp::arg("dt"), bp::arg("scale"))));
  bp::class_<ScaledResidual, bp::bases<ResidualModelAbstract>, std::shared_ptr<ScaledResidual>, boost::noncopyable>(
      "ScaledResidual", bp::init<std::shared_ptr<ResidualModelAbstract>, VectorXd>(
                            (bp::arg("inner"), bp::arg("scale"))));
  bp::class_<BrakingValue, std::shared_ptr<BrakingValue>, boost::noncopyable>(
      "BrakingValue", bp::init<std::shared_ptr<StateMultibody>, std::shared_ptr<ArmSpheres>,
                               std::shared_ptr<SolidObstacles>, VectorXd, VectorXd, VectorXd, VectorXd, VectorXd,
                               MatrixXd, double, double>(
                          (bp::arg("state"), bp::arg("spheres"), bp::arg("obstacles"), bp::arg("a_lo"),
                           bp::arg("a_hi"), bp::arg("q_lower"), bp::arg("q_upper"), bp::arg("v_max"),
                           bp::arg("reach"), bp::arg("sample_dt"), bp::arg("cylinder_relaxation"))))
      .add_property("state_dim", &BrakingValue::state_dim)
      .def("value_and_gradient", &BrakingValue::value_and_gradient);
  bp::class_<BrakingValueResidual, bp::bases<ResidualModelAbstract>, std::shared_ptr<BrakingValueResidual>,
             boost::noncopyable>(
      "BrakingValueResidual", bp::init<std::shared_ptr<StateMultibody>, std::size_t, std::shared_ptr<BrakingValue>,
                                       double>(
                                  (bp::arg("state"), bp::arg("nu"), bp::arg("value"), bp::arg("scale"))));
  bp::def("evaluate_residual", &evaluate_residual, (bp::arg("residual"), bp::arg("x"), bp::arg("u")));
}
