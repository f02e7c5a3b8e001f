// svmpc's compiled constraint rows of a fixed-base arm: Crocoddyl residuals with no Python per call.
//
// * ScaledResidual: s * r(x, u) for any Crocoddyl residual (row scaling for CSQP's conditioning);
// * SphereObstacleResidual: the K smallest sphere-obstacle signed distances, ascending, and their
//   Jacobians (svmpc/geometry/arm_collision.py's fused kernel: boxes, spheres, capsules, cylinders
//   and planes as rounded boxes in their own frames);
// * SelfPairResidual: the K smallest self-collision sphere-pair distances (self_pairs.hpp;
//   svmpc/control/self_collision_rows.py's twin);
// * StepEndAccelerationResidual: ABA(q1, v1, u) after the node's Euler step under the held torque u
//   (svmpc/control/arm_problem.py's StepEndAcceleration);
// * BrakingValue and BrakingValueResidual: the certified braking value V_b(x) and its gradient
//   (svmpc/safety/braking_value.py's BrakingValueFunction, term by term) as the terminal value row.
//
// The sphere rows read the joint placements and world Jacobians that the differential action
// model's own pinocchio pass leaves in the shared data (as Crocoddyl's frame residuals do): calc
// after ABA + updateGlobalPlacements, calcDiff after computeABADerivatives (or computeAllTerms on
// the terminal node).  The geometry is in arm_geometry.hpp, the braking value in braking_value.hpp;
// the plan check (plan_check.hpp) is the one the planar node model exposes too.  Built at run time
// by svmpc/control/native_build.py.
#include <boost/python.hpp>
#include <crocoddyl/core/residual-base.hpp>
#include <crocoddyl/multibody/data/multibody.hpp>
#include <crocoddyl/multibody/states/multibody.hpp>
#include <memory>
#include <numeric>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

#include "arm_geometry.hpp"
#include "braking_value.hpp"
#include "plan_check.hpp"
#include "self_pairs.hpp"

using crocoddyl::DataCollectorAbstract;
using crocoddyl::ResidualDataAbstract;
using crocoddyl::ResidualModelAbstract;
using crocoddyl::StateMultibody;

namespace {
pinocchio::Data* shared_pinocchio(DataCollectorAbstract* collector) {
  crocoddyl::DataCollectorMultibody* d = dynamic_cast<crocoddyl::DataCollectorMultibody*>(collector);
  if (d == nullptr) throw std::invalid_argument("the sphere rows need a multibody action model's data");
  return d->pinocchio;
}
}  // namespace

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
        scale_(scale) {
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
    const long k = obstacles_->size();
    d->Rx.setZero();
    for (long i = 0; i < static_cast<long>(this->nr_); ++i) {
      const long pair = d->order[i], s = pair / k, o = pair % k;
      const Eigen::Vector3d& c = d->centers[s];
      Eigen::Vector3d g;
      obstacles_->distance(o, c, &g);
      spheres_->distance_derivative(s, c, g, pin.J, scale_, d->Rx.row(i));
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
      d->centers[s] = spheres_->center(s, pin.oMi[spheres_->joints[s]]);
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

// r = the `rows` smallest self-collision pair distances of the arm, ascending (ties by pair index), times
// `scale`; every pair in pair order when rows >= pairs (svmpc/control/self_collision_rows.py's twin).
template <typename Scalar>
struct SelfPairDataTpl;

template <typename Scalar>
class SelfPairResidualTpl : public crocoddyl::ResidualModelAbstractTpl<Scalar> {
 public:
  typedef crocoddyl::ResidualModelAbstractTpl<Scalar> Base;
  typedef SelfPairDataTpl<Scalar> Data;

  SelfPairResidualTpl(std::shared_ptr<StateMultibody> state, std::size_t nu, std::shared_ptr<SelfPairs> pairs,
                      std::size_t rows, double scale)
      : Base(state, clamp_rows(rows, pairs), nu, true, false, false), pairs_(pairs), scale_(scale) {
    if (pairs_->spheres.mask.cols() != static_cast<long>(state->get_nv()))
      throw std::invalid_argument("self pairs: the mask's columns differ from the model's joint speeds");
    for (int j : pairs_->spheres.joints)
      if (j < 0 || j >= state->get_pinocchio()->njoints) throw std::invalid_argument("self pairs: no such joint");
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef&, const VectorRef&) override {
    Data* d = static_cast<Data*>(data.get());
    pairs_->centers(d->pinocchio->oMi, &d->centers);
    const long p = pairs_->size();
    for (long k = 0; k < p; ++k) d->distances[k] = pairs_->distance(k, d->centers);
    std::iota(d->order.begin(), d->order.end(), 0L);
    if (static_cast<long>(this->nr_) < p) {
      const std::vector<double>& distances = d->distances;
      std::partial_sort(d->order.begin(), d->order.begin() + this->nr_, d->order.end(), [&distances](long a, long b) {
        const double da = std::isnan(distances[a]) ? INFINITY : distances[a];
        const double db = std::isnan(distances[b]) ? INFINITY : distances[b];
        return da < db || (da == db && a < b);
      });
    }
    for (long i = 0; i < static_cast<long>(this->nr_); ++i) d->r[i] = scale_ * d->distances[d->order[i]];
  }
  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    calc(data, x, this->unone_);
  }

  // (calcDiff follows calc at the same point: calc's centres and order stand)
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef&, const VectorRef&) override {
    Data* d = static_cast<Data*>(data.get());
    d->Rx.setZero();
    const long nv = pairs_->spheres.mask.cols();
    for (long i = 0; i < static_cast<long>(this->nr_); ++i)
      pairs_->distance_derivative(d->order[i], d->centers, d->pinocchio->J, scale_, d->Rx.row(i).head(nv));
  }
  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const VectorRef& x) override {
    calcDiff(data, x, this->unone_);
  }

  std::shared_ptr<ResidualDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<Data>(Eigen::aligned_allocator<Data>(), this, collector);
  }
  std::shared_ptr<SelfPairs> pairs() const { return pairs_; }
  long pair_count() const { return pairs_->size(); }

 private:
  static std::size_t clamp_rows(std::size_t rows, const std::shared_ptr<SelfPairs>& pairs) {
    if (!pairs) throw std::invalid_argument("self rows need self pairs");
    return std::max<std::size_t>(1, std::min(rows, static_cast<std::size_t>(pairs->size())));
  }
  std::shared_ptr<SelfPairs> pairs_;
  double scale_;
};

template <typename Scalar>
struct SelfPairDataTpl : public crocoddyl::ResidualDataAbstractTpl<Scalar> {
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  typedef crocoddyl::ResidualDataAbstractTpl<Scalar> Base;
  template <template <typename> class Model>
  SelfPairDataTpl(Model<Scalar>* const model, DataCollectorAbstract* const collector)
      : Base(model, collector),
        pinocchio(shared_pinocchio(collector)),
        distances(model->pair_count()),
        order(model->pair_count()) {}
  pinocchio::Data* pinocchio;
  Centers centers;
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
typedef SelfPairResidualTpl<double> SelfPairResidual;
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
      .add_property("size", &SolidObstacles::size)
      .def("move", &SolidObstacles::move, (bp::arg("index"), bp::arg("origin"), bp::arg("rounding")));
  bp::class_<SphereObstacleResidual, bp::bases<ResidualModelAbstract>, std::shared_ptr<SphereObstacleResidual>,
             boost::noncopyable>(
      "SphereObstacleResidual",
      bp::init<std::shared_ptr<StateMultibody>, std::size_t, std::shared_ptr<ArmSpheres>,
               std::shared_ptr<SolidObstacles>, std::size_t, double>(
          (bp::arg("state"), bp::arg("nu"), bp::arg("spheres"), bp::arg("obstacles"), bp::arg("rows"),
           bp::arg("scale"))))
      .add_property("pairs", &SphereObstacleResidual::pairs);
  bp::class_<SelfPairs, std::shared_ptr<SelfPairs>, boost::noncopyable>(
      "SelfPairs", bp::init<bp::list, MatrixXd, VectorXd, MatrixXd, MatrixXd>(
                       (bp::arg("joints"), bp::arg("offsets"), bp::arg("radii"), bp::arg("mask"), bp::arg("pairs"))))
      .add_property("size", &SelfPairs::size);
  bp::class_<SelfPairResidual, bp::bases<ResidualModelAbstract>, std::shared_ptr<SelfPairResidual>,
             boost::noncopyable>(
      "SelfPairResidual", bp::init<std::shared_ptr<StateMultibody>, std::size_t, std::shared_ptr<SelfPairs>,
                                   std::size_t, double>(
                              (bp::arg("state"), bp::arg("nu"), bp::arg("pairs"), bp::arg("rows"), bp::arg("scale"))))
      .add_property("pairs", &SelfPairResidual::pair_count);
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
      .def("set_self_pairs", &BrakingValue::set_self_pairs, (bp::arg("pairs"), bp::arg("reach")))
      .def("set_obstacle_floors", &BrakingValue::set_obstacle_floors, (bp::arg("floors")));
  bp::class_<BrakingValueResidual, bp::bases<ResidualModelAbstract>, std::shared_ptr<BrakingValueResidual>,
             boost::noncopyable>(
      "BrakingValueResidual", bp::init<std::shared_ptr<StateMultibody>, std::size_t, std::shared_ptr<BrakingValue>,
                                       double>(
                                  (bp::arg("state"), bp::arg("nu"), bp::arg("value"), bp::arg("scale"))));
  bp::def("checked_plan", &svmpc_plan::checked_plan, (bp::arg("solver"), bp::arg("scales")));
  bp::def("evaluate_residual", &evaluate_residual, (bp::arg("residual"), bp::arg("x"), bp::arg("u")));
}
