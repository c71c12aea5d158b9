"""Variable-height CoM IS-MPC (thesis Ch. 4.3-4.5, Algorithm 2), solved with piqp.

Per axis a in (x, y, z) the state is (CoM c_a, CoM velocity cd_a, ZMP z_a) and
the input the ZMP velocity, piecewise constant over ``delta`` (4.13):

    d/dt (c, cd, z) = [[0, 1, 0], [w^2, 0, -w^2], [0, 0, 0]] (c, cd, z)
                      + (0, 0, 1) zd  [+ (0, -g, 0) on the z axis].

Each control period (10 ms) the QP over the N inputs of the horizon starting
*now* is solved. Phase between the 10 ms control period and the 60 ms
sampling: the prediction grid is t_k + i delta, i = 1..N, anchored at the
current control instant (not at a fixed 60 ms grid), so the box centres are
sampled from the footstep timeline at exactly those instants and the
stability constraints (4.22)/(4.23), which assume N uniform intervals from
t_k, hold as written; and since only 10 ms of the first input is applied, the
box is also imposed at t_k + 10 ms (one extra row), so the ZMP the robot
actually gets never trails the sliding box of the double support. The first
input is applied over one control period and (4.13) integrated exactly over
it (matrix exponential), Algorithm 2.

With ``first_input = "control-period"`` (ours) the first sampling interval is
split at the control period into two inputs (N + 1 in all, the same box
instants): with one input over the first 60 ms, the tick before a lift-off
or a touch-down must hold the ZMP in the support box for 10 ms and reach the
box sliding away 60 ms later at one constant velocity, which short double
supports make infeasible. The cost then weighs each squared input by its
duration and (4.22)/(4.23) integrate exp(-omega tau) over each input's own
interval, so both reduce to the thesis' rows when every input lasts delta.

The rotation of (4.18) is dropped as on NAO (Ch. 4.6), so the three axes are
independent QPs of N variables each (N + 1, split): cost (Ch. 4.5)
sum zd_i^2 + beta (z_{k+i} - f_{k+i})^2, box (4.18)/(4.19) on the predicted
ZMP, one equality (4.22) (x, y; periodic tail) or (4.23) (z; truncated tail).
The Hessian, the box matrix and the stability rows never change: each solver
is set up once and only its vectors are updated per tick.

A QP that fails is counted and the previous solution, shifted to the current
time, is used; the state never becomes NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import piqp
import scipy.linalg

from runtime.angles import rz
from runtime.gait.params import MpcParams

AXES = 3


@dataclass
class MpcState:
    """Model state, one row per axis (x, y, z): columns CoM [m], CoM velocity [m/s], ZMP [m]."""

    values: np.ndarray = field(default_factory=lambda: np.zeros((AXES, 3)))

    @property
    def com(self) -> np.ndarray:
        """CoM position [m], shape (3,)."""
        return self.values[:, 0].copy()

    @property
    def com_velocity(self) -> np.ndarray:
        """CoM velocity [m/s], shape (3,)."""
        return self.values[:, 1].copy()

    @property
    def zmp(self) -> np.ndarray:
        """ZMP position [m], shape (3,)."""
        return self.values[:, 2].copy()


@dataclass
class MpcStats:
    """Counters a daemon reports."""

    solves: int = 0
    failures: int = 0
    last_status: str = ""


def discretise(omega: float, gravity: float, dt: float) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """Exact discretisation of (4.13) over ``dt`` [s].

    Returns:
        (A_d [3, 3], B_d [3], d_z [3]): next = A_d s + B_d zd (+ d_z on the z axis,
        the effect of gravity over dt).
    """
    m = np.zeros((5, 5))
    m[0, 1] = 1.0
    m[1, 0] = omega**2
    m[1, 2] = -(omega**2)
    m[2, 3] = 1.0  # input column
    m[1, 4] = -gravity  # constant column (z axis only)
    e = scipy.linalg.expm(m * dt)
    return e[:3, :3].copy(), e[:3, 3].copy(), e[:3, 4].copy()


class VariableHeightMpc:
    """The IS-MPC of Ch. 4 with piqp; call :meth:`step` once per control period.

    Args:
        params: MPC parameters.
        control_period: Integration period [s] (10 ms on NAO).
        initial: Initial state [3, 3] (see :class:`MpcState`).
        frame_yaw: Heading [rad] of the horizontal frame the boxes are aligned with
            (the x and y QPs are posed in it; state and inputs stay in the world).
    """

    def __init__(self, params: MpcParams, control_period: float,
                 initial: np.ndarray, frame_yaw: float = 0.0) -> None:
        params.validate()
        self.params = params
        self.control_period = control_period
        n = params.horizon_steps
        delta = params.sampling
        omega = params.omega
        self.delta = delta
        self.offsets = delta * np.arange(1, n + 1)  # [s] prediction instants after t_k
        if params.first_input == "control-period" and control_period < delta - 1e-12:
            # the first delta split at the control period: inputs on [0, cp], [cp, delta],
            # then one per delta; the box rows stay at cp, delta, 2 delta, ..., N delta
            self.input_durations = np.array([control_period, delta - control_period]
                                            + [delta] * (n - 1))  # [s]
        else:
            self.input_durations = np.full(n, delta)  # [s]
        self.n = int(self.input_durations.size)  # inputs per axis
        self.input_starts = np.concatenate([[0.0], np.cumsum(self.input_durations)[:-1]])  # [s]
        # one more box row at t_k + control_period, where the first input is applied
        self.box_offsets = np.concatenate([[control_period], self.offsets])  # [s]
        # predicted ZMP at box_offsets[r] = z_k + sum_j G[r, j] u_j: each input's share of
        # the time up to that instant
        self._g = np.asfortranarray(np.clip(
            self.box_offsets[:, None] - self.input_starts[None, :], 0.0,
            self.input_durations[None, :]))
        prediction = self._g[1:]  # the instants t_k + i delta, where the cost pulls the ZMP
        beta = params.zmp_weight
        # sum zd^2 as an integral over the horizon (in units of delta): equal inputs as in
        # Ch. 4.5 when every input lasts delta
        self._p = np.asfortranarray(2.0 * (np.diag(self.input_durations / delta)
                                           + beta * prediction.T @ prediction))
        self._cost_gain = 2.0 * beta * prediction.T  # c = gain @ (z_k - f)
        # integral of exp(-omega tau) over each input's interval: (4.22) divides it by
        # 1 - exp(-omega T_h) (periodic tail), (4.23) does not (truncated tail)
        pieces = (np.exp(-omega * self.input_starts)
                  - np.exp(-omega * (self.input_starts + self.input_durations))) / omega
        periodic = pieces / (1.0 - np.exp(-n * delta * omega))
        self._a = [np.asfortranarray(periodic[None, :]),  # (4.22) x
                   np.asfortranarray(periodic[None, :]),  # (4.22) y
                   np.asfortranarray(pieces[None, :])]  # (4.23) z
        self.half_box = 0.5 * np.asarray(params.shrunk_box())  # [m]
        # the QPs' horizontal axes: the x and y QPs are the same problem in any rotated
        # frame (the LIP is isotropic), and the boxes are axis-aligned in this one
        self.frame_yaw = float(frame_yaw)  # [rad]
        self._world_from_frame = rz(self.frame_yaw)[:2, :2]
        self._ad, self._bd, self._dz = discretise(omega, params.gravity, control_period)
        self.state = MpcState(np.array(initial, dtype=np.float64).reshape(AXES, 3))
        self.stats = MpcStats()
        self._solvers: list[piqp.DenseSolver] = []
        self._ready = False
        self.last_solution = np.zeros((AXES, self.n))  # [m/s] ZMP velocities of the last solve
        self._last_solution_time = 0.0  # [s]

    def _new_solver(self) -> piqp.DenseSolver:
        solver = piqp.DenseSolver()
        solver.settings.eps_abs = self.params.solver_eps
        solver.settings.eps_rel = self.params.solver_eps
        solver.settings.max_iter = self.params.solver_max_iter
        solver.settings.check_duality_gap = False
        solver.settings.verbose = False
        return solver

    def frame_points(self, points: np.ndarray) -> np.ndarray:
        """World points or vectors [..., 3] in the QP frame (x, y rotated by -frame_yaw)."""
        out = np.array(points, dtype=np.float64)
        if self.frame_yaw != 0.0:
            out[..., :2] = out[..., :2] @ self._world_from_frame  # row vectors: R^T v
        return out

    def qp_vectors(self, centres: np.ndarray, targets: np.ndarray | None = None,
                   fixed_box: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                   ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """(c, b, h_l, h_u) of each axis' QP, in the QP frame.

        Args:
            centres: Box centres [N + 1, 3] (world) at :attr:`box_offsets` after t_k
                (the end of this control period, then t_k + i delta, i = 1..N).
            targets: Where the cost pulls the ZMP at t_k + i delta [N, 3] (world;
                default: the box centres there).
            fixed_box: (rows [N + 1] bool, lower [2], upper [2]): at those box instants
                the ZMP's horizontal box is this one, in the QP frame, instead of the
                centre +- the shrunk box (the vertical box stays).
        """
        s = self.frame_points(self.state.values.T).T  # columns CoM, velocity, ZMP
        omega = self.params.omega
        if targets is None:
            targets = centres[1:]
        centres = self.frame_points(centres)
        targets = self.frame_points(targets)
        lower, upper = centres - self.half_box, centres + self.half_box
        if fixed_box is not None:
            rows, box_lower, box_upper = fixed_box
            lower[rows, :2] = box_lower
            upper[rows, :2] = box_upper
        out = []
        for axis in range(AXES):
            c, cd, z = s[axis]
            cost = self._cost_gain @ (z - targets[:, axis])
            b = c + cd / omega - z
            if axis == 2:
                b -= self.params.com_height
            out.append((cost, np.array([b]), lower[:, axis] - z, upper[:, axis] - z))
        return out

    def qp_matrices(self) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """(P, G, [A_x, A_y, A_z]): the constant matrices of the three QPs."""
        return self._p, self._g, self._a

    def solve(self, t: float, centres: np.ndarray, targets: np.ndarray | None = None,
              fixed_box: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
              ) -> np.ndarray:
        """Solve the three QPs at plan time ``t`` [s]; returns the inputs [3, n] [m/s] (world).

        On a failed QP the previous solution shifted to ``t`` is returned and
        the failure counted. ``centres``, ``targets``, ``fixed_box``: :meth:`qp_vectors`.
        """
        vectors = self.qp_vectors(centres, targets, fixed_box)
        solution = np.empty((AXES, self.n))
        ok = True
        status_text = "solved"
        for axis, (cost, b, h_l, h_u) in enumerate(vectors):
            if axis == len(self._solvers):
                # set up once per axis: a failed solve stops the loop before the later
                # axes, which are set up at the next tick, never twice
                solver = self._new_solver()
                solver.setup(self._p, cost, self._a[axis], b, self._g, h_l, h_u)
                self._solvers.append(solver)
            else:
                solver = self._solvers[axis]
                solver.update(c=cost, b=b, h_l=h_l, h_u=h_u)
            status = solver.solve()
            x = solver.result.x
            if status != piqp.PIQP_SOLVED or not np.all(np.isfinite(x)):
                ok = False
                status_text = str(status)
                break
            solution[axis] = x
        if ok and self.frame_yaw != 0.0:
            solution[:2] = self._world_from_frame @ solution[:2]
        self._ready = len(self._solvers) == AXES
        self.stats.solves += 1
        self.stats.last_status = status_text
        if ok:
            self.last_solution = solution
            self._last_solution_time = t
            return solution
        self.stats.failures += 1
        return self.shifted_solution(t)

    def shifted_solution(self, t: float) -> np.ndarray:
        """The last good solution as seen from time ``t``: inputs already past dropped.

        Each input of the new horizon takes the old input running when it starts
        (zero past the old horizon's end).
        """
        elapsed = t - self._last_solution_time
        old_ends = self.input_starts + self.input_durations
        index = np.searchsorted(old_ends, elapsed + self.input_starts + 1e-9, side="right")
        out = np.zeros((AXES, self.n))
        inside = (elapsed >= -1e-9) & (index < self.n)
        out[:, inside] = self.last_solution[:, index[inside]]
        return out

    def integrate(self, zmp_velocity: np.ndarray) -> None:
        """Integrate (4.13) exactly over one control period with input [3] [m/s]."""
        u = np.where(np.isfinite(zmp_velocity), zmp_velocity, 0.0)
        s = self.state.values
        new = s @ self._ad.T + np.outer(u, self._bd)
        new[2] += self._dz
        if np.all(np.isfinite(new)):
            self.state.values = new

    def step(self, t: float, centres: np.ndarray, targets: np.ndarray | None = None,
             fixed_box: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Algorithm 2: solve at ``t``, apply the first input for one period; returns it [3]."""
        solution = self.solve(t, centres, targets, fixed_box)
        u = solution[:, 0].copy()
        self.integrate(u)
        return u

    def com_acceleration(self) -> np.ndarray:
        """CoM acceleration [m/s^2] of the model (4.7)-(4.9) at the current state."""
        s = self.state.values
        acc = self.params.omega**2 * (s[:, 0] - s[:, 2])
        acc[2] -= self.params.gravity
        return acc
