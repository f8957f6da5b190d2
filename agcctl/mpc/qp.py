"""A cvxpy problem compiled once into an OSQP solver whose vectors are updated per solve.

cvxpy compiles a DPP problem into a parametrized QP: matrices ``P``, ``A`` and vectors
``q``, ``b`` that are affine functions of the stacked parameter vector θ (its "param-to-data
mapping", ``problem.get_problem_data(cp.OSQP)[0]["param_prob"]``). When the parameters
enter only the constraint vector, as in :class:`~agcctl.mpc.model.MpcModel`, a re-solve needs
no new factorization: :class:`CompiledQp` reads the affine map θ ↦ b from that compilation
once, then per solve evaluates it (one sparse product), passes the bounds to
``osqp.OSQP.update(l=, u=)`` and solves from a warm start. That skips cvxpy's per-solve
reduction chain (see ``docs/mpc.md`` for the measured difference).

Two exact rewritings of cvxpy's form make each OSQP iteration cheaper and the warm start
better:

- cvxpy writes every inequality as its own one-sided row (``x ≥ 0`` and ``x ≤ u`` are two
  rows). Rows that are the same linear form up to a positive factor are merged into one
  two-sided OSQP row ``l ≤ a·x ≤ u``; a variable bound becomes a single row.
- When every variable has its time along its last axis, the one-stage time shift of the
  solution and of the duals is known, and :meth:`CompiledQp.shift_warm_start` starts the
  next solve from the previous solution moved one stage ahead (the receding-horizon warm
  start). Rows are matched to their one-stage-later twins by their pattern of variables,
  stages and coefficients.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Mapping
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import osqp
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["CompiledQp", "NON_FINITE_STATUS", "NO_LIMIT_S", "OsqpSettings", "POLISH_FAILED",
           "SETTINGS_REJECTED_STATUS", "SOLVED", "SOLVE_ERROR_STATUS", "START_REJECTED_STATUS",
           "INTERRUPTED", "SolveInfo", "TIME_LIMIT_STATUS", "UPDATE_REJECTED_STATUS"]

SOLVED = osqp.SolverStatus.OSQP_SOLVED
INTERRUPTED = osqp.SolverStatus.OSQP_SIGINT
"""OSQP's status when Ctrl-C stopped the solve (OSQP catches SIGINT itself while it runs)."""
TIME_LIMIT_STATUS = "run time limit reached"
"""OSQP's status text when its time limit stops a solve."""

UPDATE_REJECTED_STATUS = "update rejected"
"""Status of a solve whose new bounds were refused (by the check here or by OSQP): not run."""

START_REJECTED_STATUS = "warm start rejected"
"""Status of a solve not run because OSQP refused the warm start before it."""

SETTINGS_REJECTED_STATUS = "settings rejected"
"""Status of a solve not run because OSQP refused its time limit."""

SOLVE_ERROR_STATUS = "solve error"
"""Status of a solve whose ``osqp_solve`` returned a nonzero exit flag."""

NON_FINITE_STATUS = "non-finite solution"
"""Status of a solve that OSQP called solved but whose x, y or objective is not finite."""

POLISH_FAILED = -1
"""OSQP's ``status_polish`` when polishing was tried and failed."""

NO_LIMIT_S = 1e10
"""OSQP's default time limit, which it treats as none."""

_COEF_DIGITS = 12
"""Rows are compared after rounding their normalized coefficients to this many digits."""


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP settings used by :class:`CompiledQp` (OSQP's own names and meanings).

    Attributes:
        eps_abs: Absolute tolerance.
        eps_rel: Relative tolerance.
        max_iter: Iteration limit.
        polishing: Polish the solution once the active set is found.
        check_termination: Check the termination criteria every this many iterations.
        rho: Initial ADMM step size.
        adaptive_rho_interval: Iterations between step-size adaptations (0 = automatic).
        alpha: ADMM relaxation parameter, in (0, 2).
        check_dualgap: Also require the duality gap below the tolerances to stop.
    """

    eps_abs: float = 1e-3
    eps_rel: float = 1e-3
    max_iter: int = 4000
    polishing: bool = False
    check_termination: int = 25
    rho: float = 0.1
    adaptive_rho_interval: int = 50
    alpha: float = 1.6
    check_dualgap: bool = True


@dataclass(frozen=True)
class SolveInfo:
    """Outcome of one OSQP solve.

    Attributes:
        status: OSQP's status text (``solved``, ``run time limit reached``, …).
        solved: True for status ``solved`` only.
        iterations: ADMM iterations.
        solver_s: Time OSQP reports for the solve (its ``run_time``).
        total_s: Wall time of the call: parameter map, update, solve.
        objective: Objective value of the cvxpy problem, NaN unless solved.
        polish_failed: Polishing was tried and failed (the unpolished solution is kept).
        detail: What went wrong, in words (empty for a solved solve).
    """

    status: str
    solved: bool
    iterations: int
    solver_s: float
    total_s: float
    objective: float
    polish_failed: bool = False
    detail: str = ""


def _flag_of(exc: Exception) -> int:
    """The exit flag an OSQP call raised (``OSQPException``'s first argument), else −1."""
    code = exc.args[0] if exc.args else None
    return code if isinstance(code, int) and code != 0 else -1


def _flag_text(flag: int) -> str:
    """An OSQP exit flag with its name, e.g. ``1 (OSQP_DATA_VALIDATION_ERROR)``."""
    try:
        return f"{flag} ({osqp.SolverError(flag).name})"
    except ValueError:
        return str(flag)


def _bounds_problem(lower: np.ndarray, upper: np.ndarray, infty: float) -> str:
    """Why OSQP must not be given these bounds, in words; empty if they are fine.

    OSQP's own check (``osqp_update_data_vec``) refuses l > u only, prints a line from C
    and keeps the previous bounds; it lets NaN through. This check comes first, so that
    neither happens. It refuses NaN, a lower bound at or above OSQP's infinity or an upper
    bound at or below minus it (a row no point can meet), and l > u after OSQP's clipping
    of the bounds to ±OSQP_INFTY (so an equality row past the infinity is refused too).
    A bound past the infinity on its open side means no bound, as for OSQP.
    """
    lo, up = np.maximum(lower, -infty), np.minimum(upper, infty)   # NaN stays NaN
    if np.all((lo <= up) & (lo < infty) & (up > -infty)):
        return ""
    for name, v in (("lower", lower), ("upper", upper)):
        bad = np.flatnonzero(np.isnan(v))
        if bad.size:
            return f"{bad.size} {name} bounds are NaN (first: row {bad[0]})"
    for name, bad in (("lower", np.flatnonzero(lo >= infty)),
                      ("upper", np.flatnonzero(up <= -infty))):
        if bad.size:
            v = lower if name == "lower" else upper
            return (f"{bad.size} {name} bounds are beyond OSQP's infinity {infty:g} "
                    f"(first: row {bad[0]}, {v[bad[0]]:.6g})")
    bad = np.flatnonzero(lo > up)
    r = bad[0]
    return (f"{bad.size} rows have l > u (first: row {r}, l = {lower[r]:.6g} > "
            f"u = {upper[r]:.6g})")


def _not_finite(x: np.ndarray, y: np.ndarray, objective: float) -> str:
    """Which of a solution's parts are not finite, in words; empty if all are."""
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.sum(x) + np.sum(y) + objective):  # a NaN or ±∞ would carry
            return ""
    parts = [f"{int(np.sum(~np.isfinite(v)))} of {name}" for name, v in (("x", x), ("y", y))
             if not np.all(np.isfinite(v))]
    if not np.isfinite(objective):
        parts.append(f"the objective ({objective})")
    return " and ".join(parts) + " not finite" if parts else ""


def _depends_on_parameters(tensor, const_col: int) -> bool:
    """Whether a cvxpy parameter tensor has entries outside its constant column."""
    return tensor is not None and bool(np.any(sp.coo_array(tensor).col != const_col))


def _parameter_vector(param_prob, parameters: list[cp.Parameter],
                      values: Mapping[int, np.ndarray] | None) -> np.ndarray:
    """θ in cvxpy's layout: each parameter flattened column-major at its column, then 1."""
    theta = np.zeros(param_prob.total_param_size + 1)
    theta[-1] = 1.0
    for p in parameters:
        col = param_prob.param_id_to_col[p.id]
        value = p.value if values is None else values[p.id]
        theta[col:col + p.size] = np.asarray(value, dtype=float).ravel(order="F")
    return theta


@dataclass(frozen=True)
class _Rows:
    """OSQP rows built from cvxpy's rows: ``l ≤ A x ≤ u`` with l, u gathered from b."""

    A: sp.csr_array
    upper_src: np.ndarray   # cvxpy row giving each row's upper bound (−1: none)
    upper_scale: np.ndarray
    lower_src: np.ndarray   # cvxpy row giving each row's lower bound (−1: none)
    lower_scale: np.ndarray


def _merge_rows(AF: sp.csr_array, n_eq: int) -> _Rows:
    """Turn cvxpy's rows into two-sided OSQP rows.

    cvxpy's rows are ``AF x + b = 0`` (the first n_eq) and ``AF x + b ≥ 0``; inequality
    rows that are the same linear form up to a positive factor are merged into one.
    """
    AF = sp.csr_array(AF)
    AF.sort_indices()
    rows, up_src, up_scale, lo_src, lo_scale = [], [], [], [], []
    groups: dict[bytes, int] = {}
    for r in range(AF.shape[0]):
        lo, hi = AF.indptr[r], AF.indptr[r + 1]
        cols, coef = AF.indices[lo:hi], AF.data[lo:hi]
        if r < n_eq:  # a x + b = 0  ⇔  −b ≤ a x ≤ −b
            rows.append((cols, coef))
            up_src.append(r), up_scale.append(-1.0), lo_src.append(r), lo_scale.append(-1.0)
            continue
        # a x + b ≥ 0 with a = σ·f·â (f > 0, â's first coefficient +1):
        # σ = +1: â x ≥ −b/f (a lower bound); σ = −1: â x ≤ b/f (an upper bound)
        f = abs(coef[0])
        sigma = 1.0 if coef[0] > 0 else -1.0
        unit = coef / (sigma * f)
        key = cols.tobytes() + np.round(unit, _COEF_DIGITS).tobytes()
        g = groups.get(key)
        if g is None:
            g = groups[key] = len(rows)
            rows.append((cols, unit))
            up_src.append(-1), up_scale.append(0.0), lo_src.append(-1), lo_scale.append(0.0)
        if sigma > 0:
            if lo_src[g] >= 0:
                raise ValueError("a constraint row has two lower bounds; state it once")
            lo_src[g], lo_scale[g] = r, -1.0 / f
        else:
            if up_src[g] >= 0:
                raise ValueError("a constraint row has two upper bounds; state it once")
            up_src[g], up_scale[g] = r, 1.0 / f
    indptr = np.cumsum([0] + [len(c) for c, _ in rows])
    A = sp.csr_array((np.concatenate([d for _, d in rows]),
                      np.concatenate([c for c, _ in rows]), indptr),
                     shape=(len(rows), AF.shape[1]))
    return _Rows(A, np.array(up_src), np.array(up_scale), np.array(lo_src),
                 np.array(lo_scale))


class CompiledQp:
    """OSQP on the compiled form of a DPP cvxpy problem whose parameters enter only b.

    Args:
        problem: The cvxpy problem; its parameters must all have values.
        settings: OSQP settings.

    Attributes:
        P: The objective's matrix (n × n, symmetric), as cvxpy compiled it.
        A: The constraint matrix of the merged two-sided rows (m × n).
        n: Number of variables (columns).
        m: Number of rows.
        x: Stacked solution of the last accepted solve.
        y: Duals of the last accepted solve (one per row).

    Raises:
        ValueError: If a parameter enters ``P``, ``A`` or ``q`` (the fast path would then
            need a refactorization per solve), or if a row is bounded twice on one side.
    """

    def __init__(self, problem: cp.Problem, settings: OsqpSettings) -> None:
        self.settings = settings
        data, _, _ = problem.get_problem_data(cp.OSQP)
        pp = data[cp.settings.PARAM_PROB]
        self._pp = pp
        self._parameters = list(problem.parameters())
        n, m = pp.x.size, pp.constr_size
        # rows of the tensor: vec([AF | b]) column-major, so b is the last m rows
        tensor = sp.coo_array(pp.reduced_A.matrix_data)
        const_col = pp.total_param_size
        in_b = tensor.row >= n * m
        if np.any(tensor.col[~in_b] != const_col) or _depends_on_parameters(pp.P, const_col):
            raise ValueError("a parameter enters the constraint or objective matrix")
        if _depends_on_parameters(pp.q, const_col):
            raise ValueError("a parameter enters the linear objective term")
        self._b_map = sp.csr_array(
            (tensor.data[in_b], (tensor.row[in_b] - n * m, tensor.col[in_b])),
            shape=(m, const_col + 1))
        P, q, _, AF, _ = pp.apply_parameters(quad_obj=True)
        self._offset = float(sp.coo_array(pp.q).tocsr()[[n], :].toarray()[0, -1])
        rows = _merge_rows(AF, pp.cone_dims.zero)
        self._rows = rows
        self.A = rows.A
        self.P = sp.csc_array(P)
        self.n, self.m = n, rows.A.shape[0]
        self._columns = {v.id: (pp.var_id_to_col[v.id], v) for v in problem.variables()}
        lower, upper = self.bounds()
        self.solver = osqp.OSQP()
        self.solver.setup(sp.csc_matrix(sp.triu(P, format="csc")), q,
                          sp.csc_matrix(rows.A), lower, upper, verbose=False,
                          warm_starting=True,
                          **vars(settings))
        # osqp >= 1.0's OSQP.update and OSQP.solve drop the exit flag of the C call under
        # them (a refused update leaves the old bounds in place and the next solve then
        # answers the old problem, status solved); the pybind11 solver object they wrap
        # returns it, so the calls go to it where it is there
        raw = getattr(self.solver, "_solver", None)
        needed = ("update_data_vec", "solve", "info", "solution")
        self._raw = raw if raw is not None and all(hasattr(raw, a) for a in needed) else None
        self._infty = float(self.solver.constant("OSQP_INFTY"))
        self._start_failure = ""
        self.x = np.zeros(self.n)
        self.y = np.zeros(self.m)
        self._shifts: tuple[np.ndarray, np.ndarray] | None = None

    def bounds(self, values: Mapping[int, np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """The rows' bounds ``l``, ``u`` for given parameter values (±inf: none).

        Args:
            values: Parameter values by parameter id; None reads the cvxpy parameters.
        """
        b = self._b_map @ _parameter_vector(self._pp, self._parameters, values)
        r = self._rows
        upper = np.where(r.upper_src >= 0, r.upper_scale * b[r.upper_src], np.inf)
        lower = np.where(r.lower_src >= 0, r.lower_scale * b[r.lower_src], -np.inf)
        return lower, upper

    def solve(self, time_limit_s: float = 0.0,
              values: Mapping[int, np.ndarray] | None = None) -> SolveInfo:
        """Update the bounds from the parameters and solve from the current warm start.

        The solution is left in :attr:`x` and the duals in :attr:`y` (OSQP's sign: y > 0
        where an upper bound is active, y < 0 where a lower bound is) only when the solve
        is ``solved`` and they are finite. Otherwise :attr:`x`, :attr:`y` keep the last
        accepted solution, OSQP's iterate is put back to it, and the outcome says why:
        the bounds refused (:data:`UPDATE_REJECTED_STATUS`; the solve is not run, so the
        previous problem is never answered in its place), the warm start or the time
        limit refused, a nonzero exit flag of the solve, OSQP's status (iteration or
        time limit, infeasible, non-convex, …), or a non-finite solution.

        Args:
            time_limit_s: OSQP's time limit (s); 0 means none.
            values: Parameter values by parameter id; None reads the cvxpy parameters.

        Returns:
            The solve's outcome.

        Raises:
            KeyboardInterrupt: Ctrl-C came while OSQP ran (OSQP replaces Python's SIGINT
                handler during the solve and stops with status ``interrupted``): the
                command ends as on any other Ctrl-C instead of counting a failed solve.
                Where SIGINT is ignored (a worker process, which its parent ends), the
                solve is run again from the same warm start instead.
        """
        start = time.perf_counter()
        if self._start_failure:
            detail, self._start_failure = self._start_failure, ""
            return self._not_run(START_REJECTED_STATUS, detail, start)
        lower, upper = self.bounds(values)
        detail = _bounds_problem(lower, upper, self._infty)
        if not detail:
            flag = self._update_bounds(lower, upper)
            if flag:
                detail = f"osqp_update_data_vec returned {_flag_text(flag)}"
        if detail:
            return self._not_run(UPDATE_REJECTED_STATUS, detail, start)
        limit = time_limit_s if time_limit_s > 0 else NO_LIMIT_S
        try:
            self.solver.update_settings(time_limit=limit)
        except (osqp.OSQPException, ValueError) as exc:
            return self._not_run(SETTINGS_REJECTED_STATUS, f"time_limit = {limit:g}: "
                                 f"osqp_update_settings returned {_flag_text(_flag_of(exc))}",
                                 start)
        flag, info, x, y = self._run()
        while info.status_val == INTERRUPTED:
            if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
                raise KeyboardInterrupt
            self.warm_start(self.x, self.y)
            flag, info, x, y = self._run()
        total = time.perf_counter() - start
        status, iterations = str(info.status), int(info.iter)
        objective = float(info.obj_val) + self._offset
        solved = flag == 0 and info.status_val == SOLVED
        detail = ""
        if flag:
            status, detail = SOLVE_ERROR_STATUS, (f"osqp_solve returned {_flag_text(flag)} "
                                                  f"(status {info.status!r})")
        elif not solved:
            detail = f"OSQP status {info.status!r} after {iterations} iterations"
        else:
            detail = _not_finite(x, y, objective)
            if detail:
                status, solved = NON_FINITE_STATUS, False
                detail = f"OSQP status 'solved' but {detail}"
        if solved:
            self.x, self.y = x, y
        else:
            self.warm_start(self.x, self.y)
        return SolveInfo(
            status=status, solved=solved, iterations=iterations,
            solver_s=float(info.run_time), total_s=total,
            objective=objective if solved else float("nan"),
            polish_failed=int(info.status_polish) == POLISH_FAILED, detail=detail)

    @staticmethod
    def _not_run(status: str, detail: str, start: float) -> SolveInfo:
        return SolveInfo(status=status, solved=False, iterations=0, solver_s=0.0,
                         total_s=time.perf_counter() - start, objective=float("nan"),
                         detail=detail)

    def _update_bounds(self, lower: np.ndarray, upper: np.ndarray) -> int:
        """Give OSQP new bounds (clipped to ±OSQP_INFTY as its wrapper does); its exit flag."""
        lower = np.maximum(lower, -self._infty)
        upper = np.minimum(upper, self._infty)
        try:
            if self._raw is None:
                return int(self.solver.update(l=lower, u=upper) or 0)
            return int(self._raw.update_data_vec(q=None, l=lower, u=upper))
        except (osqp.OSQPException, ValueError) as exc:
            return _flag_of(exc)

    def _run(self):
        """One OSQP solve: ``(exit flag, info, x, y)``."""
        if self._raw is None:
            result = self.solver.solve(raise_error=False)
            return 0, result.info, result.x, result.y
        flag = int(self._raw.solve())
        solution = self._raw.solution
        return flag, self._raw.info, solution.x, solution.y

    def value(self, variable: cp.Variable, x: np.ndarray | None = None) -> np.ndarray:
        """Return ``variable``'s part of a stacked solution (default: the last one)."""
        col, v = self._columns[variable.id]
        x = self.x if x is None else x
        return x[col:col + v.size].reshape(v.shape, order="F")

    def complete(self, decisions: list[cp.Variable], x: np.ndarray | None = None,
                 values: Mapping[int, np.ndarray] | None = None) -> np.ndarray:
        """Keep the ``decisions`` of a stacked point and solve the equalities for the rest.

        The equalities are the rows whose lower and upper bounds are equal (equality
        constraints, and bounds that pin a variable) and that involve a non-decision
        variable; they must determine the other variables uniquely. This gives the exact
        trajectory of a plan, e.g. to compare a model with a simulator.

        Args:
            decisions: Variables to keep.
            x: Stacked point (default: the last solution).
            values: Parameter values by parameter id; None reads the cvxpy parameters.

        Returns:
            The completed stacked point.
        """
        x = (self.x if x is None else x).copy()
        fixed = np.zeros(self.n, dtype=bool)
        for v in decisions:
            col, _ = self._columns[v.id]
            fixed[col:col + v.size] = True
        lower, upper = self.bounds(values)
        A = sp.csr_array(self.A)
        # the equalities: equality rows and bounds with lower = upper, on a free variable
        pinned = (lower == upper) & (abs(A) @ (~fixed).astype(float) > 0)
        A_eq = sp.csc_array(A[pinned])
        rhs = lower[pinned] - A_eq[:, fixed] @ x[fixed]
        x[~fixed] = spla.spsolve(A_eq[:, ~fixed], rhs)
        return x

    def bound_rows(self, variable: cp.Variable) -> np.ndarray:
        """OSQP rows that bound ``variable``'s entries (flattened column-major), one each.

        Raises:
            ValueError: If an entry has no bound row of its own.
        """
        col, v = self._columns[variable.id]
        A = sp.csc_array(self.A)
        single = np.diff(sp.csr_array(self.A).indptr) == 1
        out = np.full(v.size, -1)
        for j in range(v.size):
            rows = A.indices[A.indptr[col + j]:A.indptr[col + j + 1]]
            rows = rows[single[rows]]
            if rows.size != 1:
                raise ValueError(f"{v.name()}[{j}] has {rows.size} bound rows, expected 1")
            out[j] = rows[0]
        return out

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> bool:
        """Start the next solve from ``x``, ``y``; whether OSQP took them.

        A start with a NaN or infinity is not passed on; a start OSQP refuses (nonzero
        exit flag) makes the next :meth:`solve` not run and report
        :data:`START_REJECTED_STATUS`.
        """
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            self._start_failure = "the warm start has non-finite entries"
            return False
        try:
            flag = int(self.solver.warm_start(x=x, y=y) or 0)
        except (osqp.OSQPException, ValueError) as exc:
            flag = _flag_of(exc)
        if flag:
            self._start_failure = f"osqp_warm_start returned {_flag_text(flag)}"
            return False
        self._start_failure = ""
        return True

    def cold_start(self) -> None:
        """Start the next solve from x = 0, y = 0."""
        self.warm_start(np.zeros(self.n), np.zeros(self.m))

    def shift_warm_start(self, stages: int = 1) -> None:
        """Start the next solve from the last solution and duals moved ``stages`` ahead.

        Stage t of the new start is stage t + stages of the last solution; the last stage
        is repeated. Every variable must have its time along its last axis. The index maps
        are built at the first call.
        """
        if self._shifts is None:
            self._shifts = self._shift_maps()
        x_shift, y_shift = self._shifts
        x, y = self.x, self.y
        for _ in range(stages):
            x, y = x[x_shift], y[y_shift]
        self.warm_start(x, y)

    def column_stages(self) -> np.ndarray:
        """The stage (time index) of each column: its place along its variable's last axis."""
        stage = np.zeros(self.n, dtype=np.int64)
        for col, v in self._columns.values():
            idx = col + np.arange(v.size).reshape(v.shape, order="F")
            stage[idx] = np.broadcast_to(np.arange(v.shape[-1]), v.shape)
        return stage

    def _shift_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """Index maps that move the stacked solution and the rows one stage ahead."""
        stage = self.column_stages()
        series = np.zeros(self.n, dtype=np.int64)  # column of stage 0 of its time series
        x_shift = np.arange(self.n)
        for col, v in self._columns.values():
            idx = col + np.arange(v.size).reshape(v.shape, order="F")
            series[idx] = idx[..., :1]
            x_shift[idx] = np.concatenate([idx[..., 1:], idx[..., -1:]], axis=-1)
        A = sp.csr_array(self.A)
        keys: dict[bytes, int] = {}
        row_key = []
        for r in range(self.m):
            cols = A.indices[A.indptr[r]:A.indptr[r + 1]]
            base = int(stage[cols].min())
            pattern = np.stack([series[cols], stage[cols] - base]).tobytes() + np.round(
                A.data[A.indptr[r]:A.indptr[r + 1]], _COEF_DIGITS).tobytes()
            keys.setdefault(pattern + base.to_bytes(8, "little"), r)
            row_key.append((pattern, base))
        y_shift = np.array([keys.get(pattern + (base + 1).to_bytes(8, "little"), r)
                            for r, (pattern, base) in enumerate(row_key)])
        return x_shift, y_shift
