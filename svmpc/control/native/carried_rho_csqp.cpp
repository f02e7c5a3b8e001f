// CSQP with its ADMM penalty carried from one solve to the next.
//
// mim_solvers 0.3.0's SolverCSQP restarts its sparse penalty rho at rho_sparse_base (0.1) at the
// start of every solve (SolverCSQP::reset_rho_vec, called after the first calc) and exposes no way
// to change that base.  In MPC the next problem is the last one shifted by a step, so the penalty the
// last solve adapted to is a better start than 0.1.  This subclass overrides only reset_rho_vec: with
// carry on, it keeps the rho the previous solve ended with (clipped to [rho_floor, rho_ceiling]) and
// applies it to the new problem's rows; with carry off it is CSQP.  Everything else (the QP, the line
// search, the callbacks, the Python attributes) is SolverCSQP's, which the Python class derives from.
// Built at run time by svmpc/control/native_build.py against the headers in the mim_solvers wheel.
#include <algorithm>
#include <boost/python.hpp>
#include <crocoddyl/core/optctrl/shooting.hpp>
#include <memory>
#include <mim_solvers/csqp.hpp>

namespace bp = boost::python;

class CarriedRhoCSQP : public mim_solvers::SolverCSQP {
 public:
  explicit CarriedRhoCSQP(std::shared_ptr<crocoddyl::ShootingProblem> problem)
      : mim_solvers::SolverCSQP(problem) {}

  void reset_rho_vec() override {
    if (!carry_ || !solved_once_) {
      solved_once_ = true;
      mim_solvers::SolverCSQP::reset_rho_vec();
      return;
    }
    rho_sparse_ = std::min(std::max(rho_sparse_, floor_), ceiling_);
    apply_rho_update(rho_sparse_);
  }

  // the next solve starts from rho_sparse_base again (e.g. after a rejected plan)
  void forget() { solved_once_ = false; }

  bool carry_ = true;
  bool solved_once_ = false;
  double floor_ = 1e-3;
  double ceiling_ = 1e3;
};

BOOST_PYTHON_MODULE(svmpc_carried_rho) {
  bp::import("mim_solvers");  // registers SolverCSQP, the base class
  bp::class_<CarriedRhoCSQP, bp::bases<mim_solvers::SolverCSQP>, boost::noncopyable>(
      "CarriedRhoCSQP", bp::init<std::shared_ptr<crocoddyl::ShootingProblem>>(bp::arg("problem")))
      .def_readwrite("carry_rho", &CarriedRhoCSQP::carry_)
      .def_readwrite("rho_floor", &CarriedRhoCSQP::floor_)
      .def_readwrite("rho_ceiling", &CarriedRhoCSQP::ceiling_)
      .def("forget_rho", &CarriedRhoCSQP::forget);
}
