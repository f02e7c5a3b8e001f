// The plan check of svmpc's MPC in C++ (svmpc/control/mpc_controller.py's _check_plan), shared by the
// compiled extensions (native_nodes.cpp, arm_rows.cpp): each exposes it as ``checked_plan``.
#pragma once
#include <boost/python.hpp>
#include <cmath>
#include <crocoddyl/core/action-base.hpp>
#include <crocoddyl/core/optctrl/shooting.hpp>
#include <crocoddyl/core/solver-base.hpp>
#include <Eigen/Dense>
#include <stdexcept>
#include <vector>

namespace svmpc_plan {
namespace bp = boost::python;
using crocoddyl::ActionDataAbstract;
using crocoddyl::ActionModelAbstract;
using Eigen::VectorXd;

// The plan a solver holds and its check, in one call (svmpc/control/mpc_controller.py's plan check):
// (violation, cost, xs (T+1, nx), us (T, nu)).  violation is the largest of the dynamics gaps
// max|xnext_k - x_{k+1}| and the unscaled row violations max(lb - g, g - ub) / scale (0 inside;
// inf for a non-finite plan, cost or row); ``scales`` holds every node's row scales, concatenated.
inline bp::tuple checked_plan(crocoddyl::SolverAbstract& solver, const VectorXd& scales) {
  const std::vector<VectorXd>& xs = solver.get_xs();
  const std::vector<VectorXd>& us = solver.get_us();
  const std::shared_ptr<crocoddyl::ShootingProblem>& problem = solver.get_problem();
  const std::size_t T = problem->get_T();
  const long nx = static_cast<long>(problem->get_nx());
  const long nu = T > 0 ? static_cast<long>(problem->get_runningModels()[0]->get_nu()) : 0;
  Eigen::MatrixXd X(T + 1, nx), U(T, nu);
  bool finite = xs.size() == T + 1 && us.size() == T;
  for (std::size_t k = 0; finite && k <= T; ++k) {
    finite = xs[k].size() == nx && xs[k].allFinite();
    if (finite) X.row(k) = xs[k].transpose();
  }
  for (std::size_t k = 0; finite && k < T; ++k) {
    finite = us[k].size() == nu && us[k].allFinite();
    if (finite) U.row(k) = us[k].transpose();
  }
  if (!finite) return bp::make_tuple(INFINITY, NAN, bp::object(), bp::object());
  double cost;
  try {
    cost = problem->calc(xs, us);
  } catch (const std::exception&) {
    return bp::make_tuple(INFINITY, NAN, X, U);
  }
  double worst = 0.0;
  long offset = 0;
  auto rows = [&](const std::shared_ptr<ActionModelAbstract>& model, const std::shared_ptr<ActionDataAbstract>& data) {
    const long ng = static_cast<long>(model->get_ng());
    if (offset + ng > scales.size()) throw std::invalid_argument("row scales do not cover every node's rows");
    const VectorXd& lower = model->get_g_lb();
    const VectorXd& upper = model->get_g_ub();
    for (long i = 0; i < ng; ++i) {
      const double excess = std::max(lower[i] - data->g[i], data->g[i] - upper[i]) / scales[offset + i];
      worst = std::isnan(excess) ? INFINITY : std::max(worst, excess);
    }
    offset += ng;
  };
  for (std::size_t k = 0; k < T; ++k) {
    const std::shared_ptr<ActionDataAbstract>& data = problem->get_runningDatas()[k];
    const double gap = (data->xnext - xs[k + 1]).cwiseAbs().maxCoeff();
    worst = std::isnan(gap) ? INFINITY : std::max(worst, gap);
    rows(problem->get_runningModels()[k], data);
  }
  rows(problem->get_terminalModel(), problem->get_terminalData());
  if (offset != scales.size()) throw std::invalid_argument("row scales do not match the problem's rows");
  if (!std::isfinite(cost) || !std::isfinite(worst)) worst = INFINITY;
  return bp::make_tuple(worst, cost, X, U);
}
}  // namespace svmpc_plan
