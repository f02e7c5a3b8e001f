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
// handed to CSQP's ADMM.  Once a QP of the same shape has been solved, the next one starts warm: from
// the step 0 (the SQP iterate, which is the shifted plan at a solve's first QP and near the solution
// at its later ones), the last QP's costates, and its multipliers pushed off zero; slacks from the rows'
// values at the step 0.  It needs about half the iterations of the cold start (the LQR without rows).
// The QP's arithmetic is a kernel templated on the state and control sizes: for the small sizes of
// the planar systems (the list in InteriorPointCSQP::kernel) Eigen's matrices have their sizes fixed at
// compile time, so the 4 x 4 products of a planar Riccati step are unrolled instead of dispatched at
// run time; any other shape runs the same code on dynamic sizes.  The one-sided rows of all nodes are
// held in one array each, so their per-row arithmetic is whole-array Eigen expressions.
// Built at run time by svmpc/control/native_build.py against the headers in the mim_solvers wheel.
// Tests: tests/unit/control/test_interior_point_qp.py (against a dense QP solved by proxsuite, and the
// fixed-size kernel against the dynamic one).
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
#include <string>
#include <vector>

namespace bp = boost::python;
using Eigen::Dynamic;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

// The interior-point QP of one problem shape (see InteriorPointCSQP::kernel).
struct QpKernel {
  virtual ~QpKernel() = default;
  virtual bool prepare() = 0;  // the rows at the current iterate; false when a row has lb == ub (no interior)
  virtual bool solve() = 0;    // true when solved (or stopped by the time budget) and published to CSQP
};

class InteriorPointCSQP : public mim_solvers::SolverCSQP {
 public:
  explicit InteriorPointCSQP(std::shared_ptr<crocoddyl::ShootingProblem> problem)
      : mim_solvers::SolverCSQP(problem) {}

  // (mim_solvers' Python binding calls SolverCSQP::solve by its qualified name, which skips an override:
  // the module binds this class's own "solve" to it, see solve_from_python)
  bool solve(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, const std::size_t maxiter,
             const bool is_feasible, const double reginit) override {
    started_ = std::chrono::steady_clock::now();
    qps_in_solve_ = 0;
    return mim_solvers::SolverCSQP::solve(init_xs, init_us, maxiter, is_feasible, reginit);
  }

  void computeDirection(const bool recalcDiff) override;

  double proximal_ = 1e-4;           // proximal weight of the Newton steps (the solution is unchanged)
  double mu_floor_scale_ = 1.0;      // the centring target is at least this x 0.1 x the infeasibility
  double elastic_ = 1e4;             // the L1 weight of a row's violation (above every multiplier of a feasible QP)
  double tolerance_ = 1e-6;          // on the complementarity, primal and dual residuals (infinity norm)
  std::size_t max_iterations_ = 50;  // interior-point iterations per QP (then ADMM)
  std::size_t admm_fallbacks_ = 0;   // QPs handed to ADMM since construction
  std::size_t solved_ = 0;           // QPs this method solved since construction
  std::size_t warm_starts_ = 0;      // QPs it started warm (ipm_warm_start) since construction
  std::size_t qps_in_solve_ = 0;     // QPs the current solve() has begun
  bool converged_ = false;           // the last QP was solved by this method
  bool trace_ = false;               // print each iteration to stderr (debugging)
  bool fixed_size_ = true;           // use a kernel with compile-time sizes where one exists for the shape
  bool warm_start_ = true;           // start a QP from the step 0 and the previous QP's multipliers
  double warm_floor_ = 1e-3;         // the warm start's least slack and multiplier
  std::string kernel_name_ = "none"; // the kernel of the last QP: "NXxNU" (fixed sizes) or "dynamic"
  double qp_seconds_ = 0.0;          // wall time spent in the QP since construction
  double last_mu_ = 0.0, last_primal_ = 0.0, last_dual_ = 0.0;  // the last QP's residuals at its end

 private:
  template <int NX, int NU>
  friend class RiccatiKernel;

  QpKernel& kernel();
  bool out_of_time() const {
    const double budget = get_max_solve_time();
    if (!std::isfinite(budget)) return false;
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count() >= budget;
  }

  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  std::unique_ptr<QpKernel> kernel_;
  std::size_t kernel_T_ = 0, kernel_nx_ = 0, kernel_nu_ = 0;
  bool kernel_fixed_ = true;
};

// A vector or matrix of compile-time size keeps it; a dynamic one gets (rows, cols).
template <class M>
void zero(M& m, Index rows, Index cols = 1) {
  if constexpr (M::SizeAtCompileTime == Dynamic) {
    m.setZero(M::RowsAtCompileTime == Dynamic ? rows : M::RowsAtCompileTime,
              M::ColsAtCompileTime == Dynamic ? cols : M::ColsAtCompileTime);
  } else {
    m.setZero();
  }
}

template <int NX, int NU>
class RiccatiKernel final : public QpKernel {
  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using MatXX = Eigen::Matrix<double, NX, NX>;
  using MatUU = Eigen::Matrix<double, NU, NU>;
  using MatUX = Eigen::Matrix<double, NU, NX>;
  using MatXU = Eigen::Matrix<double, NX, NU>;
  using MatCX = Eigen::Matrix<double, Dynamic, NX>;
  using MatCU = Eigen::Matrix<double, Dynamic, NU>;
  template <class M>
  using View = Eigen::Map<const M>;

  // One node's derivatives, viewed at the kernel's sizes (a terminal node's control parts view zeros).
  struct Node {
    View<MatXX> Fx, Lxx;
    View<MatXU> Fu, Lxu;
    View<MatUU> Luu;
    View<VecX> Lx;
    View<VecU> Lu;
    View<MatCX> Gx;
    View<MatCU> Gu;
  };

  // One node's work space (sized once per problem shape).
  struct Stage {
    Index ndx = -1, nu = -1, nc = -1, m = -1, first = 0;  // sizes; first: its one-sided rows' start in the arrays
    VectorXd gw, gw_new, weight, wc;                       // per constraint row
    VecX x, lam, xn, ln, p, h, qx;
    VecU u, un, kff, qu;
    MatXX P, Qxx, PFx;
    MatUU Quu;
    MatUX Qux, KQ;
    MatXU PFu;
    MatCX WGx;
    MatCU WGu;
    Eigen::LLT<MatUU> llt;
  };

 public:
  explicit RiccatiKernel(InteriorPointCSQP& solver) : sv_(solver) {}

  bool prepare() override {
    const auto& problem = *sv_.problem_;
    const std::size_t T = problem.get_T();
    const auto& models = problem.get_runningModels();
    const auto& datas = problem.get_runningDatas();
    const double inf = std::numeric_limits<double>::infinity();
    stages_.resize(T + 1);
    nodes_.clear();
    nodes_.reserve(T + 1);
    Index total = 0;
    bool reshaped = false;
    for (std::size_t t = 0; t <= T; ++t) {  // the rows' count (and the equality test)
      const bool terminal = t == T;
      const auto& model = terminal ? problem.get_terminalModel() : models[t];
      const VectorXd& lb = model->get_g_lb();
      const VectorXd& ub = model->get_g_ub();
      const Index nc = static_cast<Index>(model->get_ng());
      Index m = 0;
      for (Index k = 0; k < nc; ++k) {
        if (std::isfinite(lb[k]) && std::isfinite(ub[k]) && std::fabs(ub[k] - lb[k]) <= 1e-6) return false;
        m += (ub[k] < inf) + (lb[k] > -inf);
      }
      Stage& st = stages_[t];
      const Index ndx = static_cast<Index>(model->get_state()->get_ndx());
      const Index nu = terminal ? 0 : static_cast<Index>(model->get_nu());
      if (st.ndx != ndx || st.nu != nu || st.nc != nc || st.m != m || st.first != total) {
        allocate(st, ndx, nu, nc, m);
        reshaped = true;
      }
      st.first = total;
      total += m;
    }
    if (reshaped || m_total_ != total) allocate_rows(total);
    m_total_ = total;
    Index widest = 0;
    for (const Stage& st : stages_) widest = std::max(widest, st.ndx * std::max<Index>(st.nc, st.ndx));
    if (zeros_.size() < widest + 1) zeros_.setZero(widest + 1);
    for (std::size_t t = 0; t <= T; ++t) {
      const bool terminal = t == T;
      const auto& model = terminal ? problem.get_terminalModel() : models[t];
      const auto& d = terminal ? *problem.get_terminalData() : *datas[t];
      const Stage& st = stages_[t];
      const Index nx = st.ndx, nu = terminal ? nu_of_terminal() : st.nu, nc = st.nc;
      const double* z = zeros_.data();  // (the terminal node has no control: its control views are zeros)
      nodes_.push_back(Node{View<MatXX>(d.Fx.data(), nx, nx), View<MatXX>(d.Lxx.data(), nx, nx),
                            View<MatXU>(terminal ? z : d.Fu.data(), nx, nu),
                            View<MatXU>(terminal ? z : d.Lxu.data(), nx, nu),
                            View<MatUU>(terminal ? z : d.Luu.data(), nu, nu), View<VecX>(d.Lx.data(), nx),
                            View<VecU>(terminal ? z : d.Lu.data(), nu), View<MatCX>(d.Gx.data(), nc, nx),
                            View<MatCU>(terminal ? z : d.Gu.data(), nc, nu)});
      const VectorXd& lb = model->get_g_lb();
      const VectorXd& ub = model->get_g_ub();
      Index i = st.first;
      for (Index k = 0; k < nc; ++k) {
        if (ub[k] < inf) {
          row_[i] = k, sign_[i] = 1.0, b_[i] = ub[k] - d.g[k];
          ++i;
        }
        if (lb[k] > -inf) {
          row_[i] = k, sign_[i] = -1.0, b_[i] = d.g[k] - lb[k];
          ++i;
        }
      }
    }
    return true;
  }

  bool solve() override { return interior_point(); }

 private:
  // a terminal node's control views are read as (nx, NU) zeros at a fixed NU, (nx, 0) at a dynamic one
  static constexpr Index nu_of_terminal() { return NU == Dynamic ? 0 : NU; }

  static void allocate(Stage& st, Index ndx, Index nu, Index nc, Index m) {
    st.ndx = ndx, st.nu = nu, st.nc = nc, st.m = m;
    const Index nv = NU == Dynamic ? nu : NU;  // (a fixed-size control vector keeps its size at the terminal node)
    for (VectorXd* v : {&st.gw, &st.gw_new, &st.weight, &st.wc}) v->setZero(nc);
    for (VecX* v : {&st.x, &st.lam, &st.xn, &st.ln, &st.p, &st.h, &st.qx}) zero(*v, ndx);
    for (VecU* v : {&st.u, &st.un, &st.kff, &st.qu}) zero(*v, nv);
    zero(st.P, ndx, ndx), zero(st.Qxx, ndx, ndx), zero(st.PFx, ndx, ndx);
    zero(st.Quu, nv, nv), zero(st.Qux, nv, ndx), zero(st.KQ, nv, ndx), zero(st.PFu, ndx, nv);
    zero(st.WGx, nc, ndx), zero(st.WGu, nc, nv);
  }

  void allocate_rows(Index m) {
    row_.assign(static_cast<std::size_t>(m), 0);
    for (VectorXd* v : {&sign_, &b_, &s_, &z_, &ds_, &dz_, &rp_, &sigma_, &c_, &corr_, &e_, &zeta_, &de_, &dzeta_,
                        &rt_, &ee_, &rc1_, &rc2_, &corr_t_, &inv_z_, &inv_zeta_, &aw_, &aw_new_}) {
      v->setZero(m);
    }
  }

  // G w of node t (node 0: Gu du only), into out
  void constraint_values(std::size_t t, const VecX& x, const VecU& u, VectorXd& out) const {
    const Stage& st = stages_[t];
    if (st.nc == 0) return;
    const Node& d = nodes_[t];
    if (t > 0) {
      out.noalias() = d.Gx * x;
    } else {
      out.setZero();
    }
    if (t < stages_.size() - 1 && st.nu > 0) out.noalias() += d.Gu * u;
  }

  // each one-sided row's a' w = sign G_k w, from node t's G w
  void gather(std::size_t t, const VectorXd& gw, VectorXd& aw) const {
    const Stage& st = stages_[t];
    for (Index i = st.first; i < st.first + st.m; ++i) aw[i] = sign_[i] * gw[row_[i]];
  }

  // The LQR with stage Hessian H + G' diag(weight) G and gradient L + G' wc, for the rows' sigma and c:
  // factorised when refactor, then solved for the new point (xn, un) and its costates ln.
  void lqr(bool refactor) {
    const double prox = sv_.proximal_, preg = sv_.preg_, dreg = sv_.dreg_;
    const std::size_t T = stages_.size() - 1;
    for (Stage& st : stages_) {  // per constraint row: the two sides' weights and linear terms
      st.wc.setZero();
      if (refactor) st.weight.setZero();
      for (Index i = st.first; i < st.first + st.m; ++i) {
        st.wc[row_[i]] += sign_[i] * c_[i];
        if (refactor) st.weight[row_[i]] += sigma_[i];
      }
    }
    const Node& dT = nodes_[T];
    Stage& last = stages_[T];
    if (refactor) {
      last.P = dT.Lxx;
      if (last.nc > 0) {
        last.WGx.noalias() = last.weight.asDiagonal() * dT.Gx;
        last.P.noalias() += dT.Gx.transpose().lazyProduct(last.WGx);
      }
      if (!std::isnan(preg)) last.P.diagonal().array() += preg;
      last.P.diagonal().array() += prox;
    }
    last.p = dT.Lx;
    if (last.nc > 0) last.p.noalias() += dT.Gx.transpose() * last.wc;
    last.p.noalias() -= prox * last.x;
    for (int t = static_cast<int>(T) - 1; t >= 0; --t) {
      Stage& st = stages_[t];
      const Stage& next = stages_[t + 1];
      const Node& d = nodes_[t];
      const View<VecX> gap(sv_.fs_[t + 1].data(), next.ndx);
      st.h = next.p;
      st.h.noalias() += next.P * gap;
      st.qx = d.Lx;
      st.qx.noalias() += d.Fx.transpose() * st.h;
      st.qu = d.Lu;
      st.qu.noalias() += d.Fu.transpose() * st.h;
      if (st.nc > 0) {
        if (t > 0) st.qx.noalias() += d.Gx.transpose() * st.wc;
        st.qu.noalias() += d.Gu.transpose() * st.wc;
      }
      st.qx.noalias() -= prox * st.x;
      st.qu.noalias() -= prox * st.u;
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
        if (!std::isnan(dreg)) st.Quu.diagonal().array() += dreg;
        st.Quu.diagonal().array() += prox;
        st.Qxx.diagonal().array() += prox;
        st.llt.compute(st.Quu);
        if (st.llt.info() != Eigen::Success) {
          throw std::runtime_error("interior-point QP: Quu is not positive definite");  // CSQP regularises
        }
        st.KQ = st.Qux;
        st.llt.solveInPlace(st.KQ);
        st.P = st.Qxx;
        st.P.noalias() -= st.Qux.transpose().lazyProduct(st.KQ);
        st.P = 0.5 * (st.P + st.P.transpose()).eval();
        if (!std::isnan(preg)) st.P.diagonal().array() += preg;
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
      const Node& d = nodes_[t];
      st.un = -st.kff;
      st.un.noalias() -= st.KQ * st.xn;
      Stage& next = stages_[t + 1];
      next.xn = View<VecX>(sv_.fs_[t + 1].data(), next.ndx);
      next.xn.noalias() += d.Fx * st.xn;
      next.xn.noalias() += d.Fu * st.un;
    }
    for (Stage& st : stages_) {
      st.ln = st.p;
      st.ln.noalias() += st.P * st.xn;
    }
  }

  static double step_to_boundary(const VectorXd& v, const VectorXd& dv, double alpha) {
    for (Index i = 0; i < v.size(); ++i) {
      if (dv[i] < 0.0) alpha = std::min(alpha, -v[i] / dv[i]);
    }
    return alpha;
  }

  // true when the QP met the tolerance (its solution is then published to CSQP), false otherwise.
  // Elastic form: each row a'w + s - t = b with s, t >= 0 and t penalised by elastic_ in the cost, so
  // that every QP has a solution (an infeasible linearisation gets the step of least L1 violation) and
  // a feasible one keeps its solution while its multipliers are below elastic_.  Per row: z is s's
  // multiplier (the row's), zeta = elastic_ - z is t's.  (t is e_ here.)
  bool interior_point() {
    const std::size_t T = stages_.size() - 1;
    const double M = sv_.elastic_, tolerance = sv_.tolerance_;
    sv_.converged_ = false;
    bool timed_out = false;
    for (Stage& st : stages_) {  // the proximal term's centre: the SQP iterate itself
      st.x.setZero();
      st.u.setZero();
    }
    sigma_.setZero();
    c_.setZero();
    const bool warm = sv_.warm_start_ && solved_rows_ == m_total_;
    solved_rows_ = -1;  // (until this QP is published)
    if (warm) {  // after a solved QP (this solve's last, or the previous solve's): the step 0, its costates and multipliers
      sv_.warm_starts_ += 1;
      const double floor = sv_.warm_floor_;
      aw_.setZero();
      s_ = b_.array().max(0.0) + floor;
      e_ = (-b_.array()).max(0.0) + floor;
      z_ = z_.array().max(floor).min(M - floor);
      zeta_ = M - z_.array();
    } else {
      lqr(true);  // start: the QP without its rows, slacks split so that a'w + s - t = b
      for (std::size_t t = 0; t <= T; ++t) {
        Stage& st = stages_[t];
        st.x = st.xn, st.u = st.un, st.lam = st.ln;
        constraint_values(t, st.x, st.u, st.gw);
        gather(t, st.gw, aw_);
      }
      const Eigen::ArrayXd gap = (b_ - aw_).array();
      s_ = gap.max(0.0) + 1e-2;
      e_ = (-gap).max(0.0) + 1e-2;
      z_ = (1e-2 / s_.array()).min(0.5 * M);
      zeta_ = M - z_.array();
    }
    sv_.qp_iters_ = 1;
    if (m_total_ == 0) return publish();
    const double count = 2.0 * static_cast<double>(m_total_);
    for (std::size_t it = 1; it <= sv_.max_iterations_; ++it) {
      sv_.qp_iters_ = it;
      // (aw_ = a'w: set at the start, then moved along with w)
      rp_ = aw_ + s_ - e_ - b_;
      rt_ = M - z_.array() - zeta_.array();
      const double primal = std::max(rp_.lpNorm<Eigen::Infinity>(), rt_.lpNorm<Eigen::Infinity>());
      const double mu = (s_.dot(z_) + e_.dot(zeta_)) / count;
      const double dual = dual_residual();
      sv_.last_mu_ = mu, sv_.last_primal_ = primal, sv_.last_dual_ = dual;
      if (mu <= tolerance && primal <= tolerance && dual <= tolerance) {
        sv_.converged_ = true;
        break;
      }
      if (!std::isfinite(mu) || !std::isfinite(primal) || !std::isfinite(dual)) break;
      if (sv_.out_of_time()) {  // the real-time budget: the current iterate is the step (CSQP then stops)
        timed_out = true;
        break;
      }
      // the rows' barrier weights sigma = 1 / (s/z + t/zeta), the same in both passes
      inv_z_ = z_.cwiseInverse();
      inv_zeta_ = zeta_.cwiseInverse();
      sigma_ = (s_.array() * inv_z_.array() + e_.array() * inv_zeta_.array()).inverse();
      // predictor (affine scaling, target 0) and corrector (Mehrotra's centring and second-order term)
      double centering = 0.0;
      for (int pass = 0; pass < 2; ++pass) {
        // (the centring target never falls below a tenth of the infeasibility: where mu ran ahead of the
        // residuals, the iterates stuck to the boundary with the dual residual left at 1e2)
        const double target =
            pass == 0 ? 0.0 : std::max(centering * mu, 0.1 * std::min(sv_.mu_floor_scale_ * std::max(primal, dual), 1.0));
        // r_c1 = s z - target + corr1, r_c2 = t zeta - target + corr2 (corr: the predictor's products)
        rc1_ = s_.array() * z_.array() - target;
        rc2_ = e_.array() * zeta_.array() - target;
        if (pass) {
          rc1_ += corr_;
          rc2_ += corr_t_;
        }
        ee_ = rp_.array() - rc1_.array() * inv_z_.array() + (rc2_.array() + e_.array() * rt_.array()) * inv_zeta_.array();
        c_ = z_.array() + sigma_.array() * (ee_ - aw_).array();  // the LQR's linear term per row
        lqr(pass == 0);
        for (std::size_t t = 0; t <= T; ++t) {
          Stage& st = stages_[t];
          constraint_values(t, st.xn, st.un, st.gw_new);
          gather(t, st.gw_new, aw_new_);
        }
        dz_ = sigma_.array() * (aw_new_ - aw_ + ee_).array();
        ds_ = (-rc1_.array() - s_.array() * dz_.array()) * inv_z_.array();
        dzeta_ = rt_ - dz_;
        de_ = (-rc2_.array() - e_.array() * dzeta_.array()) * inv_zeta_.array();
        const double alpha_p = step_to_boundary(e_, de_, step_to_boundary(s_, ds_, 1.0));
        const double alpha_d = step_to_boundary(zeta_, dzeta_, step_to_boundary(z_, dz_, 1.0));
        if (pass == 0) {
          const double mu_aff = (s_ + alpha_p * ds_).dot(z_ + alpha_d * dz_) + (e_ + alpha_p * de_).dot(zeta_ + alpha_d * dzeta_);
          corr_ = ds_.cwiseProduct(dz_);
          corr_t_ = de_.cwiseProduct(dzeta_);
          centering = std::pow(std::min(1.0, mu_aff / count / mu), 3);
          continue;
        }
        const double alpha = std::min(1.0, 0.995 * std::min(alpha_p, alpha_d));
        for (std::size_t t = 0; t <= T; ++t) {
          Stage& st = stages_[t];
          st.x += alpha * (st.xn - st.x);
          if (t < T) st.u += alpha * (st.un - st.u);
          st.lam += alpha * (st.ln - st.lam);
        }
        aw_ += alpha * (aw_new_ - aw_);  // G w is linear in w
        s_ += alpha * ds_;
        e_ += alpha * de_;
        z_ += alpha * dz_;
        zeta_ += alpha * dzeta_;
        if (sv_.trace_) {
          std::fprintf(stderr, "it %zu mu %.2e primal %.2e dual %.2e centring %.2e step %.3g\n", it, mu, primal, dual,
                       centering, alpha);
        }
      }
    }
    return sv_.converged_ || timed_out ? publish() : false;
  }

  // the QP's stationarity residual (infinity norm) at the current iterate
  double dual_residual() {
    const std::size_t T = stages_.size() - 1;
    double worst = 0.0;
    for (std::size_t t = 0; t <= T; ++t) {
      Stage& st = stages_[t];
      const Node& d = nodes_[t];
      st.wc.setZero();
      for (Index i = st.first; i < st.first + st.m; ++i) st.wc[row_[i]] += sign_[i] * z_[i];
      if (t < T) {
        const Stage& next = stages_[t + 1];
        st.qu = d.Lu;
        st.qu.noalias() += d.Luu * st.u;
        st.qu.noalias() += d.Lxu.transpose() * st.x;
        st.qu.noalias() += d.Fu.transpose() * next.lam;
        if (st.nc > 0) st.qu.noalias() += d.Gu.transpose() * st.wc;
        worst = std::max(worst, st.qu.template lpNorm<Eigen::Infinity>());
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
      worst = std::max(worst, st.qx.template lpNorm<Eigen::Infinity>());
    }
    return worst;
  }

  // hand the QP's solution to CSQP's SQP: the step, the bound multipliers, the costates
  bool publish() {
    const std::size_t T = stages_.size() - 1;
    for (std::size_t t = 0; t <= T; ++t) {
      const Stage& st = stages_[t];
      sv_.dx_[t] = st.x;
      sv_.dxtilde_[t] = st.x;
      sv_.Vx_[t] = st.lam;
      sv_.Vxx_[t].setZero();
      sv_.y_[t].setZero();
      for (Index i = st.first; i < st.first + st.m; ++i) sv_.y_[t][row_[i]] += sign_[i] * z_[i];
      if (t < T) {
        sv_.du_[t] = st.u.head(st.nu);
        sv_.dutilde_[t] = st.u.head(st.nu);
      }
    }
    sv_.solved_ += 1;
    solved_rows_ = m_total_;
    return true;
  }

  InteriorPointCSQP& sv_;
  std::vector<Stage> stages_;
  std::vector<Node> nodes_;
  VectorXd zeros_;
  Index m_total_ = -1;
  Index solved_rows_ = -1;  // the rows of the last QP this kernel solved (-1: none; its z_ and costates are kept)
  // the one-sided rows of every node, node by node: a_i = sign_i G_{row_i}, a_i' w <= b_i
  std::vector<Index> row_;
  VectorXd sign_, b_, s_, z_, ds_, dz_, rp_, sigma_, c_, corr_, aw_, aw_new_;
  VectorXd e_, zeta_, de_, dzeta_, rt_, ee_, rc1_, rc2_, corr_t_, inv_z_, inv_zeta_;  // e_: the elastic slack t
};

// The kernel for the problem's shape: compile-time sizes for these (state, control) sizes when every
// node has them, the dynamic kernel otherwise.
template <int NX, int NU>
bool fixed_kernel(InteriorPointCSQP& solver, std::size_t nx, std::size_t nu, std::unique_ptr<QpKernel>& out,
                  std::string& name) {
  if (nx != NX || nu != NU) return false;
  out = std::make_unique<RiccatiKernel<NX, NU>>(solver);
  name = std::to_string(NX) + "x" + std::to_string(NU);
  return true;
}

QpKernel& InteriorPointCSQP::kernel() {
  const std::size_t T = problem_->get_T();
  const auto& models = problem_->get_runningModels();
  const std::size_t nx = problem_->get_terminalModel()->get_state()->get_ndx();
  const std::size_t nu = T > 0 ? models[0]->get_nu() : 0;
  bool uniform = T > 0;
  for (const auto& model : models) uniform = uniform && model->get_state()->get_ndx() == nx && model->get_nu() == nu;
  const bool fixed = fixed_size_ && uniform;
  if (kernel_ && T == kernel_T_ && nx == kernel_nx_ && nu == kernel_nu_ && fixed == kernel_fixed_) return *kernel_;
  kernel_T_ = T, kernel_nx_ = nx, kernel_nu_ = nu, kernel_fixed_ = fixed;
  kernel_.reset();
  // the planar systems' shapes (an arm's 12 x 6 gained nothing: docs/performance.md, "Arms")
  if (!(fixed && (fixed_kernel<2, 1>(*this, nx, nu, kernel_, kernel_name_) ||
                  fixed_kernel<3, 1>(*this, nx, nu, kernel_, kernel_name_) ||
                  fixed_kernel<3, 2>(*this, nx, nu, kernel_, kernel_name_) ||
                  fixed_kernel<4, 2>(*this, nx, nu, kernel_, kernel_name_) ||
                  fixed_kernel<5, 2>(*this, nx, nu, kernel_, kernel_name_)))) {
    kernel_ = std::make_unique<RiccatiKernel<Dynamic, Dynamic>>(*this);
    kernel_name_ = "dynamic";
  }
  return *kernel_;
}

void InteriorPointCSQP::computeDirection(const bool recalcDiff) {
  const auto start = std::chrono::steady_clock::now();
  qps_in_solve_ += 1;
  QpKernel& qp = kernel();
  const bool interior = qp.prepare();
  if (!(interior && qp.solve())) {
    // no interior (an equality row) or not solved in the budget: CSQP's ADMM QP
    const std::size_t spent = interior ? qp_iters_ : 0;
    mim_solvers::SolverCSQP::computeDirection(recalcDiff);
    qp_iters_ += spent;
    admm_fallbacks_ += 1;
  }
  qp_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

bool solve_from_python(InteriorPointCSQP& self, const std::vector<VectorXd>& init_xs = crocoddyl::DEFAULT_VECTOR,
                       const std::vector<VectorXd>& init_us = crocoddyl::DEFAULT_VECTOR, std::size_t maxiter = 100,
                       bool is_feasible = false, double reginit = NAN) {
  return self.solve(init_xs, init_us, maxiter, is_feasible, reginit);
}
BOOST_PYTHON_FUNCTION_OVERLOADS(solve_overloads, solve_from_python, 1, 6)

BOOST_PYTHON_MODULE(svmpc_interior_point) {
  bp::import("mim_solvers");  // registers SolverCSQP, the base class
  bp::class_<InteriorPointCSQP, bp::bases<mim_solvers::SolverCSQP>, boost::noncopyable>(
      "InteriorPointCSQP", bp::init<std::shared_ptr<crocoddyl::ShootingProblem>>(bp::arg("problem")))
      .def("solve", solve_from_python,
           solve_overloads(bp::args("self", "init_xs", "init_us", "maxiter", "is_feasible", "regInit"),
                           "CSQP's solve, with the interior-point QP's clock started"))
      .def_readwrite("ipm_tolerance", &InteriorPointCSQP::tolerance_)
      .def_readwrite("ipm_max_iterations", &InteriorPointCSQP::max_iterations_)
      .def_readwrite("ipm_proximal", &InteriorPointCSQP::proximal_)
      .def_readwrite("ipm_elastic", &InteriorPointCSQP::elastic_)
      .def_readwrite("ipm_mu_floor", &InteriorPointCSQP::mu_floor_scale_)
      .def_readwrite("ipm_trace", &InteriorPointCSQP::trace_)
      .def_readwrite("ipm_fixed_size", &InteriorPointCSQP::fixed_size_)
      .def_readwrite("ipm_warm_start", &InteriorPointCSQP::warm_start_)
      .def_readwrite("ipm_warm_floor", &InteriorPointCSQP::warm_floor_)
      .def_readonly("ipm_kernel", &InteriorPointCSQP::kernel_name_)
      .def_readonly("ipm_solved", &InteriorPointCSQP::solved_)
      .def_readonly("ipm_warm_starts", &InteriorPointCSQP::warm_starts_)
      .def_readonly("qps_in_solve", &InteriorPointCSQP::qps_in_solve_)
      .def_readonly("admm_fallbacks", &InteriorPointCSQP::admm_fallbacks_)
      .def_readonly("ipm_converged", &InteriorPointCSQP::converged_)
      .def_readonly("qp_seconds", &InteriorPointCSQP::qp_seconds_)
      .def_readonly("ipm_mu", &InteriorPointCSQP::last_mu_)
      .def_readonly("ipm_primal", &InteriorPointCSQP::last_primal_)
      .def_readonly("ipm_dual", &InteriorPointCSQP::last_dual_);
}
