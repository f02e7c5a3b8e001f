// svmpc's compiled shooting node: a Crocoddyl action model whose numbers come from generated C.
//
// One generic model serves every system.  The per-node numbers (Euler step and Jacobians, task and
// user costs with their derivatives, every constraint row but the value row) are one C function
// generated from the system's JAX trace (svmpc/systems/c_code.py) and loaded from a shared library;
// the terminal value row V_s(x_h) >= margin is a multilinear interpolation of a grid value (the same
// interpolant as svmpc/safety/grid_value_function.py).  Built at run time by
// svmpc/control/native_build.py against the headers that ship in the Crocoddyl wheels.
//
// Generated function signatures (flat row-major outputs, in this order):
//   running:  f(x, u, p, out) -> xnext[n] A[n n] B[n m] cost[1] lx[n] lu[m] lxx[n n] luu[m m] lxu[n m]
//                                g[k] gx[k n] gu[k m]
//   terminal: f(x, p, out)    -> cost[1] lx[n] lxx[n n] g[k] gx[k n]
#include <dlfcn.h>

#include <boost/python.hpp>
#include <cmath>
#include <crocoddyl/core/action-base.hpp>
#include <crocoddyl/core/optctrl/shooting.hpp>
#include <crocoddyl/core/solver-base.hpp>
#include <crocoddyl/core/states/euclidean.hpp>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "plan_check.hpp"

namespace bp = boost::python;
using crocoddyl::ActionDataAbstract;
using crocoddyl::ActionModelAbstract;
using crocoddyl::ActionModelBase;
using Eigen::VectorXd;
typedef Eigen::Ref<const VectorXd> VectorRef;
typedef Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> RowMajorMap;
typedef void (*RunningFunction)(const double*, const double*, const double*, double*);
typedef void (*TerminalFunction)(const double*, const double*, double*);

// A shared library of generated node functions (closed when the last model using it is gone).
class NodeLibrary {
 public:
  explicit NodeLibrary(const std::string& path) : path_(path) {
    handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (handle_ == nullptr) throw std::runtime_error(std::string("cannot load ") + path + ": " + dlerror());
  }
  ~NodeLibrary() {
    if (handle_ != nullptr) dlclose(handle_);
  }
  void* symbol(const std::string& name) const {
    void* address = dlsym(handle_, name.c_str());
    if (address == nullptr) throw std::runtime_error("no symbol " + name + " in " + path_);
    return address;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  void* handle_;
};

// Multilinear interpolation of values on a regular grid, with its exact gradient.  Periodic axes
// wrap; a state outside a non-periodic axis is projected onto the grid (extrapolate=True).
class GridValue {
 public:
  GridValue(const VectorXd& values, bp::list shape, bp::list lower, bp::list spacing, bp::list periodic) {
    dim_ = static_cast<int>(bp::len(shape));
    if (dim_ < 1 || dim_ > 12) throw std::invalid_argument("grid dimension must be in 1..12");
    long size = 1;
    for (int a = 0; a < dim_; ++a) {
      shape_.push_back(bp::extract<int>(shape[a]));
      lower_.push_back(bp::extract<double>(lower[a]));
      inv_h_.push_back(1.0 / bp::extract<double>(spacing[a])());
      periodic_.push_back(bp::extract<bool>(periodic[a]));
      if (shape_.back() < 2) throw std::invalid_argument("every grid axis needs at least 2 nodes");
      size *= shape_.back();
    }
    if (size != values.size()) throw std::invalid_argument("grid values do not match the grid shape");
    strides_.assign(dim_, 1);
    for (int a = dim_ - 2; a >= 0; --a) strides_[a] = strides_[a + 1] * shape_[a + 1];
    values_.assign(values.data(), values.data() + values.size());
  }

  int dim() const { return dim_; }

  // V(x); gradient written to `gradient` (size dim).
  double evaluate(const double* x, double* gradient) const {
    long lo[12], hi[12];
    double w[12];
    for (int a = 0; a < dim_; ++a) {
      const int n = shape_[a];
      double position = (x[a] - lower_[a]) * inv_h_[a];
      long i0, i1;
      if (periodic_[a]) {
        if (!std::isfinite(position)) return fill_nan(gradient);
        position = std::fmod(position, static_cast<double>(n));
        if (position < 0.0) position += n;
        i0 = std::min(static_cast<long>(position), static_cast<long>(n - 1));
        i1 = i0 + 1 < n ? i0 + 1 : 0;
      } else {
        if (std::isnan(position)) return fill_nan(gradient);
        position = std::min(std::max(position, 0.0), n - 1.0);
        i0 = std::min(static_cast<long>(position), static_cast<long>(n - 2));
        i1 = i0 + 1;
      }
      lo[a] = i0 * strides_[a];
      hi[a] = i1 * strides_[a];
      w[a] = position - i0;
    }
    double value = 0.0;
    for (int a = 0; a < dim_; ++a) gradient[a] = 0.0;
    const long corners = 1L << dim_;
    for (long corner = 0; corner < corners; ++corner) {
      long offset = 0;
      double factors[12];
      for (int a = 0; a < dim_; ++a) {
        const bool high = (corner >> a) & 1;
        offset += high ? hi[a] : lo[a];
        factors[a] = high ? w[a] : 1.0 - w[a];
      }
      const double v = values_[offset];
      double product = 1.0;
      for (int a = 0; a < dim_; ++a) product *= factors[a];
      value += v * product;
      for (int a = 0; a < dim_; ++a) {
        double others = 1.0;
        for (int b = 0; b < dim_; ++b)
          if (b != a) others *= factors[b];
        gradient[a] += ((corner >> a) & 1) ? v * others : -v * others;
      }
    }
    for (int a = 0; a < dim_; ++a) gradient[a] *= inv_h_[a];
    return value;
  }

  bp::tuple value_and_gradient(const VectorXd& x) const {
    if (x.size() != dim_) throw std::invalid_argument("state size does not match the grid");
    VectorXd gradient(dim_);
    const double value = evaluate(x.data(), gradient.data());
    return bp::make_tuple(value, gradient);
  }

 private:
  double fill_nan(double* gradient) const {
    for (int a = 0; a < dim_; ++a) gradient[a] = NAN;
    return NAN;
  }
  int dim_;
  std::vector<int> shape_;
  std::vector<long> strides_;
  std::vector<double> lower_, inv_h_, values_;
  std::vector<bool> periodic_;
};

class NativeNodeModel;

struct NativeNodeData : public ActionDataAbstract {
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  explicit NativeNodeData(ActionModelAbstract* model, std::size_t out_size, std::size_t nx, std::size_t nu)
      : ActionDataAbstract(model), out(out_size, 0.0), at_x(nx), at_u(nu), value_gradient(nx) {
    at_x.setConstant(NAN);
    at_u.setConstant(NAN);
    value_gradient.setZero();
  }
  std::vector<double> out;  // the generated function's outputs at (at_x, at_u)
  VectorXd at_x, at_u;
  bool computed = false;
  long version = -1;  // the model's parameter version the outputs were computed with
  VectorXd value_gradient;
};

class NativeNodeModel : public ActionModelAbstract {
 public:
  NativeNodeModel(std::shared_ptr<NodeLibrary> library, const std::string& symbol, std::size_t nx,
                  std::size_t nu, bool terminal, std::size_t code_rows, const VectorXd& parameters,
                  std::shared_ptr<GridValue> value, double value_scale)
      : ActionModelAbstract(std::make_shared<crocoddyl::StateVector>(nx), nu, 1,
                            code_rows + (value ? 1 : 0), 0),
        library_(library),
        terminal_(terminal),
        k_(code_rows),
        parameters_(parameters),
        value_(value),
        value_scale_(value_scale) {
    if (parameters_.size() == 0) parameters_ = VectorXd::Zero(1);
    if (value_ && static_cast<std::size_t>(value_->dim()) != nx)
      throw std::invalid_argument("the value grid's dimension differs from the state's");
    const std::size_t n = nx, m = nu;
    if (terminal) {
      terminal_function_ = reinterpret_cast<TerminalFunction>(library->symbol(symbol));
      out_size_ = 1 + n + n * n + k_ + k_ * n;
    } else {
      running_function_ = reinterpret_cast<RunningFunction>(library->symbol(symbol));
      out_size_ = n + n * n + n * m + 1 + n + m + n * n + m * m + n * m + k_ + k_ * n + k_ * m;
    }
  }

  void calc(const std::shared_ptr<ActionDataAbstract>& data, const VectorRef& x, const VectorRef& u) override {
    NativeNodeData* d = static_cast<NativeNodeData*>(data.get());
    if (terminal_) return calc(data, x);
    evaluate(d, x, &u);
    const std::size_t n = state_->get_nx(), m = nu_;
    const double* o = d->out.data();
    d->xnext = Eigen::Map<const VectorXd>(o, n);
    const std::size_t cost = n + n * n + n * m;
    d->cost = o[cost];
    const std::size_t g = cost + 1 + n + m + n * n + m * m + n * m;
    if (k_ > 0) d->g.head(k_) = Eigen::Map<const VectorXd>(o + g, k_);
  }

  void calc(const std::shared_ptr<ActionDataAbstract>& data, const VectorRef& x) override {
    NativeNodeData* d = static_cast<NativeNodeData*>(data.get());
    if (!terminal_) {  // a running node evaluated without control: Crocoddyl's convention, u = 0
      const VectorXd zero = VectorXd::Zero(nu_);
      calc(data, x, zero);
      d->xnext = x;
      return;
    }
    evaluate(d, x, nullptr);
    const double* o = d->out.data();
    const std::size_t n = state_->get_nx();
    d->cost = o[0];
    const std::size_t g = 1 + n + n * n;
    if (k_ > 0) d->g.head(k_) = Eigen::Map<const VectorXd>(o + g, k_);
    if (value_) d->g[k_] = value_scale_ * value_->evaluate(x.data(), d->value_gradient.data());
  }

  void calcDiff(const std::shared_ptr<ActionDataAbstract>& data, const VectorRef& x,
                const VectorRef& u) override {
    NativeNodeData* d = static_cast<NativeNodeData*>(data.get());
    if (terminal_) return calcDiff(data, x);
    evaluate(d, x, &u);
    const long n = static_cast<long>(state_->get_nx()), m = static_cast<long>(nu_), k = static_cast<long>(k_);
    const double* o = d->out.data() + n;
    d->Fx = RowMajorMap(o, n, n);
    o += n * n;
    d->Fu = RowMajorMap(o, n, m);
    o += n * m + 1;
    d->Lx = Eigen::Map<const VectorXd>(o, n);
    o += n;
    d->Lu = Eigen::Map<const VectorXd>(o, m);
    o += m;
    d->Lxx = RowMajorMap(o, n, n);
    o += n * n;
    d->Luu = RowMajorMap(o, m, m);
    o += m * m;
    d->Lxu = RowMajorMap(o, n, m);
    o += n * m + k;
    if (k > 0) {
      d->Gx.topRows(k) = RowMajorMap(o, k, n);
      d->Gu.topRows(k) = RowMajorMap(o + k * n, k, m);
    }
  }

  void calcDiff(const std::shared_ptr<ActionDataAbstract>& data, const VectorRef& x) override {
    NativeNodeData* d = static_cast<NativeNodeData*>(data.get());
    if (!terminal_) {
      const VectorXd zero = VectorXd::Zero(nu_);
      calcDiff(data, x, zero);
      d->Fx.setIdentity();
      d->Fu.setZero();
      d->Lu.setZero();
      d->Luu.setZero();
      d->Lxu.setZero();
      return;
    }
    evaluate(d, x, nullptr);
    const long n = static_cast<long>(state_->get_nx()), k = static_cast<long>(k_);
    const double* o = d->out.data() + 1;
    d->Lx = Eigen::Map<const VectorXd>(o, n);
    o += n;
    d->Lxx = RowMajorMap(o, n, n);
    o += n * n + k;
    if (k > 0) d->Gx.topRows(k) = RowMajorMap(o, k, n);
    if (value_) {
      d->g[k] = value_scale_ * value_->evaluate(x.data(), d->value_gradient.data());
      d->Gx.row(k) = value_scale_ * d->value_gradient.transpose();
    }
  }

  std::shared_ptr<ActionDataAbstract> createData() override {
    return std::allocate_shared<NativeNodeData>(Eigen::aligned_allocator<NativeNodeData>(), this, out_size_,
                                                state_->get_nx(), nu_);
  }

  bool checkData(const std::shared_ptr<ActionDataAbstract>& data) override {
    return std::dynamic_pointer_cast<NativeNodeData>(data) != nullptr;
  }

  std::shared_ptr<ActionModelBase> cloneAsDouble() const override {
    return std::make_shared<NativeNodeModel>(*this);
  }
  std::shared_ptr<ActionModelBase> cloneAsFloat() const override {
    throw std::runtime_error("svmpc's native node model is double precision only");
  }

  // Task parameters (the goal, the cost weights): a new task takes effect at the next evaluation.
  void set_parameters(const VectorXd& parameters) {
    if (parameters.size() != parameters_.size()) throw std::invalid_argument("wrong number of task parameters");
    parameters_ = parameters;
    parameters_version_ += 1;
  }
  const VectorXd& get_parameters() const { return parameters_; }
  bool is_terminal() const { return terminal_; }
  std::size_t code_rows() const { return k_; }
  void set_bounds(const VectorXd& lower, const VectorXd& upper) {
    if (lower.size() != static_cast<long>(ng_) || upper.size() != static_cast<long>(ng_))
      throw std::invalid_argument("bounds must have one entry per row");
    g_lb_ = lower;
    g_ub_ = upper;
  }
  VectorXd lower() const { return g_lb_; }
  VectorXd upper() const { return g_ub_; }
  void set_lower(const VectorXd& lower) { set_bounds(lower, g_ub_); }
  void set_upper(const VectorXd& upper) { set_bounds(g_lb_, upper); }

  // Python-facing calls take plain vectors: eigenpy's Ref conversion of a small numpy array handed this
  // module a dangling copy (measured); the solvers call the Ref overloads from C++.
  void py_calc(const std::shared_ptr<ActionDataAbstract>& data, const VectorXd& x, const VectorXd& u) {
    check_sizes(x, &u);
    calc(data, x, u);
  }
  void py_calc_terminal(const std::shared_ptr<ActionDataAbstract>& data, const VectorXd& x) {
    check_sizes(x, nullptr);
    calc(data, x);
  }
  void py_calcDiff(const std::shared_ptr<ActionDataAbstract>& data, const VectorXd& x, const VectorXd& u) {
    check_sizes(x, &u);
    calcDiff(data, x, u);
  }
  void py_calcDiff_terminal(const std::shared_ptr<ActionDataAbstract>& data, const VectorXd& x) {
    check_sizes(x, nullptr);
    calcDiff(data, x);
  }

 private:
  void check_sizes(const VectorXd& x, const VectorXd* u) const {
    if (x.size() != static_cast<long>(state_->get_nx())) throw std::invalid_argument("x has the wrong size");
    if (u != nullptr && u->size() != static_cast<long>(nu_)) throw std::invalid_argument("u has the wrong size");
  }

  // The generated outputs at (x, u), computed once per point (calc then calcDiff reuse them).
  void evaluate(NativeNodeData* d, const VectorRef& x, const VectorRef* u) {
    if (d->computed && d->version == parameters_version_ && d->at_x == x && (u == nullptr || d->at_u == *u)) return;
    if (u == nullptr)
      terminal_function_(x.data(), parameters_.data(), d->out.data());
    else
      running_function_(x.data(), u->data(), parameters_.data(), d->out.data());
    d->at_x = x;
    if (u != nullptr) d->at_u = *u;
    d->computed = true;
    d->version = parameters_version_;
  }

  std::shared_ptr<NodeLibrary> library_;  // keeps the functions loaded
  bool terminal_;
  std::size_t k_;
  VectorXd parameters_;
  long parameters_version_ = 0;
  std::shared_ptr<GridValue> value_;
  double value_scale_;
  std::size_t out_size_ = 0;
  RunningFunction running_function_ = nullptr;
  TerminalFunction terminal_function_ = nullptr;
};

BOOST_PYTHON_MODULE(svmpc_native_nodes) {
  bp::def("checked_plan", &svmpc_plan::checked_plan, (bp::arg("solver"), bp::arg("scales")));
  bp::class_<NodeLibrary, std::shared_ptr<NodeLibrary>, boost::noncopyable>("NodeLibrary",
                                                                           bp::init<std::string>())
      .add_property("path", bp::make_function(&NodeLibrary::path, bp::return_value_policy<bp::copy_const_reference>()));
  bp::class_<GridValue, std::shared_ptr<GridValue>, boost::noncopyable>(
      "GridValue", bp::init<VectorXd, bp::list, bp::list, bp::list, bp::list>())
      .add_property("dim", &GridValue::dim)
      .def("value_and_gradient", &GridValue::value_and_gradient);
  bp::class_<NativeNodeModel, bp::bases<ActionModelAbstract>, std::shared_ptr<NativeNodeModel>,
             boost::noncopyable>("NativeNodeModel",
                                 bp::init<std::shared_ptr<NodeLibrary>, std::string, std::size_t, std::size_t, bool,
                                          std::size_t, VectorXd, std::shared_ptr<GridValue>, double>())
      .def("calc", &NativeNodeModel::py_calc)
      .def("calc", &NativeNodeModel::py_calc_terminal)
      .def("calcDiff", &NativeNodeModel::py_calcDiff)
      .def("calcDiff", &NativeNodeModel::py_calcDiff_terminal)
      .def("createData", &NativeNodeModel::createData)
      .def("set_parameters", &NativeNodeModel::set_parameters)
      .add_property("parameters", bp::make_function(&NativeNodeModel::get_parameters,
                                                    bp::return_value_policy<bp::copy_const_reference>()))
      .add_property("code_rows", &NativeNodeModel::code_rows)
      .add_property("ng", &NativeNodeModel::get_ng)
      .add_property("nh", &NativeNodeModel::get_nh)
      .add_property("ng_T", &NativeNodeModel::get_ng_T)
      .add_property("nh_T", &NativeNodeModel::get_nh_T)
      .add_property("nr", &NativeNodeModel::get_nr)
      .add_property("is_terminal", &NativeNodeModel::is_terminal)
      .add_property("g_lb", &NativeNodeModel::lower, &NativeNodeModel::set_lower)
      .add_property("g_ub", &NativeNodeModel::upper, &NativeNodeModel::set_upper);
}
