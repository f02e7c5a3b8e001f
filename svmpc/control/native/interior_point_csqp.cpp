// CSQP's SQP with an interior-point QP in place of its ADMM QP.
//
// mim_solvers' SolverCSQP solves each SQP subproblem (an LQR with two-sided bounds on
// G_x dx + G_u du) by ADMM: cheap iterations, but hundreds of them where rows become active or
// the problem is ill conditioned.  This subclass overrides only SolverCSQP::computeDirection with a
// primal-dual interior-point method (Mehrotra's predictor-corrector) whose every iteration is one
// Riccati factorisation over the stages and two solves with it, so a QP converges in 10-30
// iterations.  The SQP around it (its line search, merit function, KKT test, callbacks, time
// budget, the Python attributes) is SolverCSQP's: the step goes into dx_/du_, the bound multipliers
// into y_ (CSQP's sign: upper bound > 0, lower < 0) and the costates into Vx_ (with Vxx_ = 0, so
// CSQP's lag_mul_ = Vx_ + Vxx_ dx are the costates), which is all its line search and KKT test read.
//
// The QP at an iterate (xs, us), in the tangent space (dx_0 = 0; node 0's rows act on du only, as
// in CSQP):
//   min  sum_t 1/2 [dx;du]' [Lxx Lxu; Lux Luu] [dx;du] + Lx' dx + Lu' du  +  1/2 dx_T' LxxT dx_T + LxT' dx_T
//   s.t. dx_{t+1} = Fx dx_t + Fu du_t + fs_{t+1},   lb - g <= Gx dx + Gu du <= ub - g.
// Each finite bound is a one-sided row a' w <= b (a = +-G's row), made elastic: a' w + s - t = b
// with slacks s, t >= 0 and M t in the cost (M = elastic_, above the multipliers of a feasible QP),
// so every QP has a solution and an infeasible linearisation gets the step of least L1 violation.
// Eliminating the slacks and multipliers from the Newton system leaves an LQR whose stage Hessian is
// H + G' diag(sigma) G (sigma = 1 / (s/z + t/zeta), summed over a row's two sides), solved for the
// new point directly: the dynamics are linear, so every iterate is dynamically feasible.  A small
// proximal term steadies the Newton steps without moving the solution, and the centring target
// stays above a tenth of the infeasibility (else mu can run ahead and stick the iterates to the
// boundary).  A QP with a row lb == ub (no interior), or one not solved in max_iterations_, is
// handed to CSQP's ADMM.
// Built at run time by svmpc/control/native_build.py against the headers in the mim_solvers wheel.
// Tests: tests/unit/control/test_interior_point_qp.py (against a dense QP solved by proxsuite).
#include <Eigen/Cholesky>
#include <algorithm>
#include <boost/python.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <crocoddyl/core/optctrl/shooting.hpp>
#include <limits>
#include <memory>
#include <mim_solvers/csqp.hpp>
#include <stdexcept>
#include <vector>

namespace bp = boost::python;
using Eigen::MatrixXd;
using Eigen::VectorXd;

// One node's QP data and work space (sized once per problem shape).
struct Stage {
  std::size_t ndx = 0, nu = 0, nc = 0, m = 0;
  std::vector<std::size_t> row;  // one-sided row i -> constraint row k
  VectorXd sign, b;              // a_i = sign_i G_k,  a_i' w <= b_i
  VectorXd s, z, ds, dz, rp, sigma, c, corr, gw, gw_new, weight, wc;
  VectorXd e, zeta, de, dzeta, rt, ee, rc1, rc2, corr_t, inv_z, inv_zeta;  // the elastic slack t (e), its multiplier
  VectorXd x, u, lam, xn, un, ln, p, kff, h, qx, qu;
  MatrixXd P, Qxx, Quu, Qux, KQ, PFu, PFx, WGx, WGu;
  Eigen::LLT<MatrixXd> llt;
};

class InteriorPointCSQP : public mim_solvers::SolverCSQP {
 public:
  explicit InteriorPointCSQP(std::shared_ptr<crocoddyl::ShootingProblem> problem)
      : mim_solvers::SolverCSQP(problem) {}

  bool solve(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, const std::size_t maxiter,
             const bool is_feasible, const double reginit) override {
    started_ = std::chrono::steady_clock::now();
    return mim_solvers::SolverCSQP::solve(init_xs, init_us, maxiter, is_feasible, reginit);
  }

  void computeDirection(const bool recalcDiff) override {
    const auto start = std::chrono::steady_clock::now();
    const bool interior = prepare();
    if (!(interior && interior_point())) {
      // no interior (an equality row) or not solved in the budget: CSQP's ADMM QP
      const std::size_t spent = interior ? qp_iters_ : 0;
      mim_solvers::SolverCSQP::computeDirection(recalcDiff);
      qp_iters_ += spent;
      admm_fallbacks_ += 1;
    }
    qp_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }

  double proximal_ = 1e-4;           // proximal weight of the Newton steps (the solution is unchanged)
  double mu_floor_scale_ = 1.0;      // the centring target is at least this x 0.1 x the infeasibility
  double elastic_ = 1e4;             // the L1 weight of a row's violation (above every multiplier of a feasible QP)
  double tolerance_ = 1e-6;          // on the complementarity, primal and dual residuals (infinity norm)
  std::size_t max_iterations_ = 50;  // interior-point iterations per QP (then ADMM)
  std::size_t admm_fallbacks_ = 0;   // QPs handed to ADMM since construction
  std::size_t solved_ = 0;           // QPs this method solved since construction
  bool converged_ = false;           // the last QP was solved by this method
  bool trace_ = false;               // print each iteration to stderr (debugging)
  double qp_seconds_ = 0.0;          // wall time spent in the QP since construction
  double last_mu_ = 0.0, last_primal_ = 0.0, last_dual_ = 0.0;  // the last QP's residuals at its end

 private:
  // The one-sided rows of every node (false when a row has lb == ub: no interior).
  bool prepare() {
    const std::size_t T = problem_->get_T();
    const auto& models = problem_->get_runningModels();
    const auto& datas = problem_->get_runningDatas();
    const double inf = std::numeric_limits<double>::infinity();
    stages_.resize(T + 1);
    m_total_ = 0;
    for (std::size_t t = 0; t <= T; ++t) {
      const bool terminal = t == T;
      const auto& model = terminal ? problem_->get_terminalModel() : models[t];
      const auto& data = terminal ? problem_->get_terminalData() : datas[t];
      Stage& st = stages_[t];
      const std::size_t ndx = model->get_state()->get_ndx();
      const std::size_t nu = terminal ? 0 : model->get_nu();
      const std::size_t nc = model->get_ng();
      const VectorXd& lb = model->get_g_lb();
      const VectorXd& ub = model->get_g_ub();
      std::size_t m = 0;
      for (std::size_t k = 0; k < nc; ++k) {
        if (std::isfinite(lb[k]) && std::isfinite(ub[k]) && std::fabs(ub[k] - lb[k]) <= 1e-6) return false;
        m += (ub[k] < inf) + (lb[k] > -inf);
      }
      if (st.ndx != ndx || st.nu != nu || st.nc != nc || st.m != m) allocate(st, ndx, nu, nc, m);
      std::size_t i = 0;
      for (std::size_t k = 0; k < nc; ++k) {
        if (ub[k] < inf) {
          st.row[i] = k, st.sign[i] = 1.0, st.b[i] = ub[k] - data->g[k];
          ++i;
        }
        if (lb[k] > -inf) {
          st.row[i] = k, st.sign[i] = -1.0, st.b[i] = data->g[k] - lb[k];
          ++i;
        }
      }
      m_total_ += m;
    }
    return true;
  }

  static void allocate(Stage& st, std::size_t ndx, std::size_t nu, std::size_t nc, std::size_t m) {
    st.ndx = ndx, st.nu = nu, st.nc = nc, st.m = m;
    st.row.assign(m, 0);
    for (VectorXd* v : {&st.sign, &st.b, &st.s, &st.z, &st.ds, &st.dz, &st.rp, &st.sigma, &st.c, &st.corr, &st.e,
                        &st.zeta, &st.de, &st.dzeta, &st.rt, &st.ee, &st.rc1, &st.rc2, &st.corr_t, &st.inv_z, &st.inv_zeta}) {
      v->setZero(m);
    }
    for (VectorXd* v : {&st.gw, &st.gw_new, &st.weight, &st.wc}) v->setZero(nc);
    for (VectorXd* v : {&st.x, &st.lam, &st.xn, &st.ln, &st.p, &st.h, &st.qx}) v->setZero(ndx);
    for (VectorXd* v : {&st.u, &st.un, &st.kff, &st.qu}) v->setZero(nu);
    st.P.setZero(ndx, ndx), st.Qxx.setZero(ndx, ndx), st.PFx.setZero(ndx, ndx);
    st.Quu.setZero(nu, nu), st.Qux.setZero(nu, ndx), st.KQ.setZero(nu, ndx), st.PFu.setZero(ndx, nu);
    st.WGx.setZero(nc, ndx), st.WGu.setZero(nc, nu);
  }

  const crocoddyl::ActionDataAbstract& data(std::size_t t) const {
    return t == problem_->get_T() ? *problem_->get_terminalData() : *problem_->get_runningDatas()[t];
  }

  // G w of node t (node 0: Gu du only), into out
  void constraint_values(std::size_t t, const VectorXd& x, const VectorXd& u, VectorXd& out) const {
    const Stage& st = stages_[t];
    if (st.nc == 0) return;
    const auto& d = data(t);
    if (t > 0) {
      out.noalias() = d.Gx * x;
    } else {
      out.setZero();
    }
    if (st.nu > 0) out.noalias() += d.Gu * u;
  }

  // The LQR with stage Hessian H + G' diag(weight) G and gradient L + G' wc, for the rows' sigma and c:
  // factorised when refactor, then solved for the new point (xn, un) and its costates ln.
  void lqr(bool refactor) {
    const std::size_t T = problem_->get_T();
    for (std::size_t t = 0; t <= T; ++t) {  // per constraint row: the two sides' weights and linear terms
      Stage& st = stages_[t];
      st.wc.setZero();
      if (refactor) st.weight.setZero();
      for (std::size_t i = 0; i < st.m; ++i) {
        st.wc[st.row[i]] += st.sign[i] * st.c[i];
        if (refactor) st.weight[st.row[i]] += st.sigma[i];
      }
    }
    const auto& dT = data(T);
    Stage& last = stages_[T];
    if (refactor) {
      last.P = dT.Lxx;
      if (last.nc > 0) {
        last.WGx.noalias() = last.weight.asDiagonal() * dT.Gx;
        last.P.noalias() += dT.Gx.transpose().lazyProduct(last.WGx);
      }
      if (!std::isnan(preg_)) last.P.diagonal().array() += preg_;
      last.P.diagonal().array() += proximal_;
    }
    last.p = dT.Lx;
    if (last.nc > 0) last.p.noalias() += dT.Gx.transpose() * last.wc;
    last.p.noalias() -= proximal_ * last.x;
    for (int t = static_cast<int>(T) - 1; t >= 0; --t) {
      Stage& st = stages_[t];
      const Stage& next = stages_[t + 1];
      const auto& d = data(t);
      st.h = next.p;
      st.h.noalias() += next.P * fs_[t + 1];
      st.qx = d.Lx;
      st.qx.noalias() += d.Fx.transpose() * st.h;
      st.qu = d.Lu;
      st.qu.noalias() += d.Fu.transpose() * st.h;
      if (st.nc > 0) {
        if (t > 0) st.qx.noalias() += d.Gx.transpose() * st.wc;
        st.qu.noalias() += d.Gu.transpose() * st.wc;
      }
      st.qx.noalias() -= proximal_ * st.x;
      st.qu.noalias() -= proximal_ * st.u;
      if (refactor) {
        st.PFu.noalias() = next.P.lazyProduct(d.Fu);
        st.PFx.noalias() = next.P.lazyProduct(d.Fx);
        st.Quu = d.Luu;
        st.Quu.noalias() += d.Fu.transpose().lazyProduct(st.PFu);
        st.Qux = d.Lxu.transpose();
        st.Qux.noalias() += st.PFu.transpose().lazyProduct(d.Fx);
        st.Qxx = d.Lxx;
        st.Qxx.noalias() += d.Fx.transpose().lazyProduct(st.PFx);
        if (st.nc > 0) {
          st.WGu.noalias() = st.weight.asDiagonal() * d.Gu;
          st.Quu.noalias() += d.Gu.transpose().lazyProduct(st.WGu);
          if (t > 0) {
            st.WGx.noalias() = st.weight.asDiagonal() * d.Gx;
            st.Qux.noalias() += st.WGu.transpose().lazyProduct(d.Gx);
            st.Qxx.noalias() += d.Gx.transpose().lazyProduct(st.WGx);
          }
        }
        if (!std::isnan(dreg_)) st.Quu.diagonal().array() += dreg_;
        st.Quu.diagonal().array() += proximal_;
        st.Qxx.diagonal().array() += proximal_;
        st.llt.compute(st.Quu);
        if (st.llt.info() != Eigen::Success) {
          throw std::runtime_error("interior-point QP: Quu is not positive definite");  // CSQP regularises
        }
        st.KQ = st.Qux;
        st.llt.solveInPlace(st.KQ);
        st.P = st.Qxx;
        st.P.noalias() -= st.Qux.transpose().lazyProduct(st.KQ);
        st.P = 0.5 * (st.P + st.P.transpose()).eval();
        if (!std::isnan(preg_)) st.P.diagonal().array() += preg_;
      }
      st.kff = st.qu;
      st.llt.solveInPlace(st.kff);
      st.p = st.qx;
      st.p.noalias() -= st.KQ.transpose() * st.qu;  // Qux' k with k = -Quu^-1 qu
    }
    // forward: u_t = -Quu^-1 (Qux x_t + qu), costate lambda_t = P_t x_t + p_t
    stages_[0].xn.setZero();  // x_0 is fixed
    for (std::size_t t = 0; t < T; ++t) {
      Stage& st = stages_[t];
      const auto& d = data(t);
      st.un = -st.kff;
      st.un.noalias() -= st.KQ * st.xn;
      Stage& next = stages_[t + 1];
      next.xn = fs_[t + 1];
      next.xn.noalias() += d.Fx * st.xn;
      next.xn.noalias() += d.Fu * st.un;
    }
    for (std::size_t t = 0; t <= T; ++t) {
      Stage& st = stages_[t];
      st.ln = st.p;
      st.ln.noalias() += st.P * st.xn;
    }
  }

  static double step_to_boundary(const VectorXd& v, const VectorXd& dv, double alpha) {
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      if (dv[i] < 0.0) alpha = std::min(alpha, -v[i] / dv[i]);
    }
    return alpha;
  }

  bool out_of_time() const {
    const double budget = get_max_solve_time();
    if (!std::isfinite(budget)) return false;
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count() >= budget;
  }

  // true when the QP met the tolerance (its solution is then published to CSQP), false otherwise.
  // Elastic form: each row a'w + s - t = b with s, t >= 0 and t penalised by elastic_ in the cost, so
  // that every QP has a solution (an infeasible linearisation gets the step of least L1 violation) and
  // a feasible one keeps its solution while its multipliers are below elastic_.  Per row: z is s's
  // multiplier (the row's), zeta = elastic_ - z is t's.
  bool interior_point() {
    const std::size_t T = problem_->get_T();
    const double M = elastic_;
    converged_ = false;
    bool timed_out = false;
    for (std::size_t t = 0; t <= T; ++t) {
      Stage& st = stages_[t];
      st.sigma.setZero();
      st.c.setZero();
      st.x.setZero();  // the proximal term's centre: the SQP iterate itself
      st.u.setZero();
    }
    lqr(true);  // start: the QP without its rows, slacks split so that a'w + s - t = b
    for (std::size_t t = 0; t <= T; ++t) {
      Stage& st = stages_[t];
      st.x = st.xn, st.u = st.un, st.lam = st.ln;
      constraint_values(t, st.x, st.u, st.gw);
      for (std::size_t i = 0; i < st.m; ++i) {
        const double gap = st.b[i] - st.sign[i] * st.gw[st.row[i]];
        st.s[i] = std::max(gap, 0.0) + 1e-2;
        st.e[i] = std::max(-gap, 0.0) + 1e-2;  // the elastic slack t
        st.z[i] = std::min(1e-2 / st.s[i], 0.5 * M);
        st.zeta[i] = M - st.z[i];
      }
    }
    qp_iters_ = 1;
    if (m_total_ == 0) return publish();
    const double count = 2.0 * static_cast<double>(m_total_);
    for (std::size_t it = 1; it <= max_iterations_; ++it) {
      qp_iters_ = it;
      double mu = 0.0, primal = 0.0;
      for (std::size_t t = 0; t <= T; ++t) {
        Stage& st = stages_[t];  // (st.gw = G w: set at the start, then moved along with w)
        for (std::size_t i = 0; i < st.m; ++i) {
          st.rp[i] = st.sign[i] * st.gw[st.row[i]] + st.s[i] - st.e[i] - st.b[i];
          st.rt[i] = M - st.z[i] - st.zeta[i];
        }
        if (st.m > 0) primal = std::max({primal, st.rp.lpNorm<Eigen::Infinity>(), st.rt.lpNorm<Eigen::Infinity>()});
        mu += st.s.dot(st.z) + st.e.dot(st.zeta);
      }
      mu /= count;
      const double dual = dual_residual();
      last_mu_ = mu, last_primal_ = primal, last_dual_ = dual;
      if (mu <= tolerance_ && primal <= tolerance_ && dual <= tolerance_) {
        converged_ = true;
        break;
      }
      if (!std::isfinite(mu) || !std::isfinite(primal) || !std::isfinite(dual)) break;
      if (out_of_time()) {  // the real-time budget: the current iterate is the step (CSQP then stops)
        timed_out = true;
        break;
      }
      // the rows' barrier weights sigma = 1 / (s/z + t/zeta), the same in both passes
      for (std::size_t t = 0; t <= T; ++t) {
        Stage& st = stages_[t];
        for (std::size_t i = 0; i < st.m; ++i) {
          st.inv_z[i] = 1.0 / st.z[i];
          st.inv_zeta[i] = 1.0 / st.zeta[i];
          st.sigma[i] = 1.0 / (st.s[i] * st.inv_z[i] + st.e[i] * st.inv_zeta[i]);
        }
      }
      // predictor (affine scaling, target 0) and corrector (Mehrotra's centring and second-order term)
      double centering = 0.0;
      for (int pass = 0; pass < 2; ++pass) {
        for (std::size_t t = 0; t <= T; ++t) {
          Stage& st = stages_[t];
          // (the centring target never falls below a tenth of the infeasibility: where mu ran ahead of the
          // residuals, the iterates stuck to the boundary with the dual residual left at 1e2)
          const double target = pass == 0 ? 0.0 : std::max(centering * mu, 0.1 * std::min(mu_floor_scale_ * std::max(primal, dual), 1.0));
          for (std::size_t i = 0; i < st.m; ++i) {
            // r_c1 = s z - target + corr1, r_c2 = t zeta - target + corr2 (corr: the predictor's products)
            const double rc1 = st.s[i] * st.z[i] - target + (pass ? st.corr[i] : 0.0);
            const double rc2 = st.e[i] * st.zeta[i] - target + (pass ? st.corr_t[i] : 0.0);
            st.ee[i] = st.rp[i] - rc1 * st.inv_z[i] + (rc2 + st.e[i] * st.rt[i]) * st.inv_zeta[i];
            st.rc1[i] = rc1, st.rc2[i] = rc2;
          }
          // the LQR's linear term per row: z + sigma (ee - a'w)
          for (std::size_t i = 0; i < st.m; ++i) {
            st.c[i] = st.z[i] + st.sigma[i] * (st.ee[i] - st.sign[i] * st.gw[st.row[i]]);
          }
        }
        lqr(pass == 0);
        double alpha_p = 1.0, alpha_d = 1.0;
        for (std::size_t t = 0; t <= T; ++t) {
          Stage& st = stages_[t];
          constraint_values(t, st.xn, st.un, st.gw_new);
          for (std::size_t i = 0; i < st.m; ++i) {
            const double a_dw = st.sign[i] * (st.gw_new[st.row[i]] - st.gw[st.row[i]]);
            st.dz[i] = st.sigma[i] * (a_dw + st.ee[i]);
            st.ds[i] = (-st.rc1[i] - st.s[i] * st.dz[i]) * st.inv_z[i];
            st.dzeta[i] = st.rt[i] - st.dz[i];
            st.de[i] = (-st.rc2[i] - st.e[i] * st.dzeta[i]) * st.inv_zeta[i];
          }
          alpha_p = step_to_boundary(st.s, st.ds, alpha_p);
          alpha_p = step_to_boundary(st.e, st.de, alpha_p);
          alpha_d = step_to_boundary(st.z, st.dz, alpha_d);
          alpha_d = step_to_boundary(st.zeta, st.dzeta, alpha_d);
        }
        if (pass == 0) {
          double mu_aff = 0.0;
          for (std::size_t t = 0; t <= T; ++t) {
            Stage& st = stages_[t];
            mu_aff += (st.s + alpha_p * st.ds).dot(st.z + alpha_d * st.dz) +
                      (st.e + alpha_p * st.de).dot(st.zeta + alpha_d * st.dzeta);
            st.corr = st.ds.cwiseProduct(st.dz);
            st.corr_t = st.de.cwiseProduct(st.dzeta);
          }
          centering = std::pow(std::min(1.0, mu_aff / count / mu), 3);
          continue;
        }
        const double alpha = std::min(1.0, 0.995 * std::min(alpha_p, alpha_d));
        for (std::size_t t = 0; t <= T; ++t) {
          Stage& st = stages_[t];
          st.x += alpha * (st.xn - st.x);
          if (t < T) st.u += alpha * (st.un - st.u);
          st.gw += alpha * (st.gw_new - st.gw);  // G w is linear in w
          st.lam += alpha * (st.ln - st.lam);
          st.s += alpha * st.ds;
          st.e += alpha * st.de;
          st.z += alpha * st.dz;
          st.zeta += alpha * st.dzeta;
        }
        if (trace_) {
          std::fprintf(stderr, "it %zu mu %.2e primal %.2e dual %.2e centring %.2e step %.3g\n", it, mu, primal, dual,
                       centering, alpha);
        }
      }
    }
    return converged_ || timed_out ? publish() : false;
  }

  // the QP's stationarity residual (infinity norm) at the current iterate
  double dual_residual() {
    const std::size_t T = problem_->get_T();
    double worst = 0.0;
    for (std::size_t t = 0; t <= T; ++t) {
      Stage& st = stages_[t];
      const auto& d = data(t);
      st.wc.setZero();
      for (std::size_t i = 0; i < st.m; ++i) st.wc[st.row[i]] += st.sign[i] * st.z[i];
      if (t < T) {
        const Stage& next = stages_[t + 1];
        st.qu = d.Lu;
        st.qu.noalias() += d.Luu * st.u;
        st.qu.noalias() += d.Lxu.transpose() * st.x;
        st.qu.noalias() += d.Fu.transpose() * next.lam;
        if (st.nc > 0) st.qu.noalias() += d.Gu.transpose() * st.wc;
        worst = std::max(worst, st.qu.lpNorm<Eigen::Infinity>());
        if (t == 0) continue;  // x_0 is fixed
        st.qx = d.Lx;
        st.qx.noalias() += d.Lxx * st.x;
        st.qx.noalias() += d.Lxu * st.u;
        st.qx.noalias() += d.Fx.transpose() * next.lam;
      } else {
        st.qx = d.Lx;
        st.qx.noalias() += d.Lxx * st.x;
      }
      if (st.nc > 0) st.qx.noalias() += d.Gx.transpose() * st.wc;
      st.qx -= st.lam;
      worst = std::max(worst, st.qx.lpNorm<Eigen::Infinity>());
    }
    return worst;
  }

  // hand the QP's solution to CSQP's SQP: the step, the bound multipliers, the costates
  bool publish() {
    const std::size_t T = problem_->get_T();
    for (std::size_t t = 0; t <= T; ++t) {
      const Stage& st = stages_[t];
      dx_[t] = st.x;
      dxtilde_[t] = st.x;
      Vx_[t] = st.lam;
      Vxx_[t].setZero();
      y_[t].setZero();
      for (std::size_t i = 0; i < st.m; ++i) y_[t][st.row[i]] += st.sign[i] * st.z[i];
      if (t < T) {
        du_[t] = st.u;
        dutilde_[t] = st.u;
      }
    }
    solved_ += 1;
    return true;
  }

  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  std::vector<Stage> stages_;
  std::size_t m_total_ = 0;
};

BOOST_PYTHON_MODULE(svmpc_interior_point) {
  bp::import("mim_solvers");  // registers SolverCSQP, the base class
  bp::class_<InteriorPointCSQP, bp::bases<mim_solvers::SolverCSQP>, boost::noncopyable>(
      "InteriorPointCSQP", bp::init<std::shared_ptr<crocoddyl::ShootingProblem>>(bp::arg("problem")))
      .def_readwrite("ipm_tolerance", &InteriorPointCSQP::tolerance_)
      .def_readwrite("ipm_max_iterations", &InteriorPointCSQP::max_iterations_)
      .def_readwrite("ipm_proximal", &InteriorPointCSQP::proximal_)
      .def_readwrite("ipm_elastic", &InteriorPointCSQP::elastic_)
      .def_readwrite("ipm_mu_floor", &InteriorPointCSQP::mu_floor_scale_)
      .def_readwrite("ipm_trace", &InteriorPointCSQP::trace_)
      .def_readonly("ipm_solved", &InteriorPointCSQP::solved_)
      .def_readonly("admm_fallbacks", &InteriorPointCSQP::admm_fallbacks_)
      .def_readonly("ipm_converged", &InteriorPointCSQP::converged_)
      .def_readonly("qp_seconds", &InteriorPointCSQP::qp_seconds_)
      .def_readonly("ipm_mu", &InteriorPointCSQP::last_mu_)
      .def_readonly("ipm_primal", &InteriorPointCSQP::last_primal_)
      .def_readonly("ipm_dual", &InteriorPointCSQP::last_dual_);
}
