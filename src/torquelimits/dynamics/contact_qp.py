"""Per-frame friction-pyramid contact forces by quadratic programming (issue 4).

For every frame with active contacts we solve

    minimise_lam  J(lam) = ||W - G lam||^2 + eps ||lam||^2
    subject to    lam >= 0,   sum_i lam_{c,i} <= mu lam_{c,0}   for every active contact c,

where ``W`` (6,) is the root wrench that RNEA's root row gives (force, moment about the root
joint origin, world axes: the net external wrench the body needs; this is the full first six
rows ``M[0:6, :] qdd + C[0:6]``, not the paper's ``M[1:6,1:6] qdd[1:6]``), ``G`` (6, K n) maps
the stacked pyramid coefficients of the n active contacts to it (:func:`contacts.contact_jacobian`)
and ``K = 1 + sides``.

Decisions and why
-----------------
* ``eps = 1e-4`` (N^2 per unit lam^2 relative to the wrench misfit): when several contacts
  share the load, ``G`` has a large null space (K n columns, 6 rows) and the misfit alone does
  not fix the split; ``eps ||lam||^2`` makes the problem strictly convex, so the forces are
  unique (the minimum-norm split), while changing the achieved wrench by only about
  ``eps / sigma^2`` relative (sigma^2: smallest non-zero eigenvalue of ``G G^T``, >= 1e-2 for
  foot contacts ~0.1 m apart), i.e. well under 1 %.
* The QP data ``H = 2 (G^T G + eps I)``, ``g = -2 G^T W`` are built inside one CasADi Function
  that takes ``G`` and ``W`` as inputs and calls a ``ca.conic`` solver whose Hessian and
  constraint sparsity are fixed per active-contact count n. That Function is evaluated with
  ``Function.map(batch, 'thread', threads)`` over blocks of frames: there is no Python-level
  call per frame, and frames without contact never reach the solver.
* Four-sided pyramids (the default) are solved in ``3 n`` variables instead of ``5 n``.
  With ``B = [n, t1, t2, -t1, -t2]`` the columns of ``G`` for ``-t1, -t2`` are the negated
  ``t1, t2`` columns, so with ``x_c = (lam_n, d1, d2)``, ``d1 = lam_t1 - lam_-t1``,
  ``d2 = lam_t2 - lam_-t2`` and ``G'`` the ``n, t1, t2`` columns of ``G``, ``G lam = G' x``.
  The reduced problem is ``min ||W - G' x||^2 + eps ||x||^2`` s.t. ``lam_n >= 0`` and
  ``mu lam_n - s1 d1 - s2 d2 >= 0`` for the four sign pairs ``s1, s2 = +-1`` (i.e.
  ``|d1| + |d2| <= mu lam_n``), and ``lam = R(x) = (lam_n, max(d1, 0), max(d2, 0),
  max(-d1, 0), max(-d2, 0))``. Proof that ``R(x*) = lam*``: (i) ``R`` maps feasible ``x``
  to feasible ``lam`` with ``J(R(x)) = J'(x)`` (same ``G lam``; the tangential sum is
  ``|d1| + |d2|``; one of each opposite pair is 0, so ``||lam||^2 = ||x||^2``); (ii) any
  feasible ``lam`` maps to a feasible ``x`` (``|d1| + |d2| <= sum lam_t <= mu lam_n``) with
  ``J'(x) <= J(lam)``, because ``(a - b)^2 <= a^2 + b^2`` for ``a, b >= 0``. Hence both
  problems have the same optimal value, ``R(x*)`` attains it, and by strict convexity it is
  the unique ``lam*``. The reduced QP has fewer variables and a less degenerate active set
  (the opposite-pair bounds disappear): measured 1.7x faster at 4 contacts and 2.0-2.3x at
  6-8 (``benchmarks/bench_contact_qp.py``, interleaved with the general formulation).
  The certificate below is still evaluated for the original 5 n problem: the reduced
  multipliers (face ``y_s >= 0``, bound ``z_n >= 0``) give original ones, friction
  ``Y = sum_s y_s`` and bounds ``z_t1 = 2 sum_{s1=-1} y_s + 2 eps max(-d1, 0)``,
  ``z_-t1 = 2 sum_{s1=+1} y_s + 2 eps max(d1, 0)`` (same for ``t2``),
  which satisfy the original KKT conditions exactly when the reduced ones hold:
  stationarity ``grad J = Y friction_row + z`` by substitution, dual feasibility by
  construction, complementarity because a face with ``s1 = -1`` cannot be active while
  ``d1 > 0`` (its value is ``>= 2 d1``), and likewise for the other signs. Other side
  counts use the general problem.
* Default solver ``daqp`` (dual active set, exact up to rounding). OSQP (ADMM) is selectable
  but at its default tolerances it stops early along the directions where ``eps ||lam||^2`` is
  the only curvature and returns wrong force splits while reporting success, so its default
  options here are tight (``eps_abs = eps_rel = 1e-10``, polishing on). Measured with
  ``benchmarks/bench_contact_qp.py`` (casadi 3.8.2, 2 shared cores, 4 contacts, against an
  exact NNLS reference, default reduced formulation, zero-copy evaluation): daqp 7.3
  us/frame mapped (13.4 for the whole solve), force error <= 3e-9 N, 100 % certified; OSQP
  defaults 39 us/frame, force errors up to 150 N, 0.1 % certified; OSQP 1e-6 + polish 55
  us/frame, errors up to 13 N, 26 % certified; OSQP 1e-10 + polish (this module's OSQP
  default) 180 us/frame, errors <= 1.5e-3 N, 100 % certified. One Python-level call per
  frame (OSQP defaults) was 13x slower than mapped daqp. At 8 contacts daqp takes 16-18
  us/frame for the QP and 25-27 us/frame for the whole solve, against 65-70 and 70-87
  us/frame for the committed 5 n version with DM conversion (same interleaved run).
* The mapped Function is evaluated through ``Function.buffer()`` on NumPy memory, not by
  calling it with arrays: CasADi's NumPy <-> DM conversion takes about 130 ns per input
  and 80 ns per output element, which at 8 contacts (6 x 24 inputs per frame) cost more
  than the QPs themselves. Outputs are bit-identical to a normal call.
* qpOASES prints its copyright banner whenever an instance is created (at construction
  and when a mapped Function allocates per-thread memory), before CasADi passes it
  ``printLevel``; it prints through CasADi's Python stdout, which is redirected to nowhere
  while qpOASES solvers are built and evaluated (other Python output in that window is
  lost too; only the qpoases solver is affected).
* Every frame is checked independently of what the solver reports (solver statuses are not
  available per frame from a mapped Function anyway): the returned coefficients are projected
  onto the pyramid (clip at 0, shrink the tangential part if it exceeds ``mu lam_n``; this
  moves a correct solution by rounding only and makes the friction constraints hold exactly),
  and the solver's multipliers, clipped to be dual feasible, give a Lagrangian duality gap
  ``gap >= J(lam) - J*``. Because ``J`` is ``2 eps``-strongly convex,
  ``||lam - lam*|| <= sqrt(gap / eps)``, and ``||f - f*|| <= ||B|| sqrt(gap / eps)``: a
  certified bound, in newtons, on the error of the frame's stacked contact forces
  (``force_error_bound``). A frame is ``'ok'`` when this bound is at most ``force_tol`` and
  the objective is not below the unconstrained optimum ``J_u = eps W^T (G G^T + eps I)^-1 W``
  (a consistency check that catches corrupt output); otherwise it is ``'failed'`` and its
  forces, coefficients, residual and objective are NaN.
* ``'infeasible'``: the QP always has the feasible point ``lam = 0``, so it is never
  infeasible itself; the status names frames whose hard-constrained version ``G lam = W``,
  ``lam`` in the pyramids, has no solution to within ``infeasible_rtol``: the certified optimum
  leaves ``||W - G lam|| > infeasible_rtol ||W||`` (6-vector norms, the metric the QP
  minimises), e.g. a motion that asks the ground to pull, or a spurious contact during flight.
  Their forces are the certified optimum (the best the contacts can do) and are kept; the
  unexplained wrench is in ``residual``.
"""

from __future__ import annotations

import contextlib
import io
import json
import threading
from dataclasses import dataclass
from typing import Any, Iterator, Mapping

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from torquelimits.dynamics.contacts import PyramidBasis, contact_jacobian, pyramid_basis

__all__ = [
    "QP_STATUSES",
    "DEFAULT_EPS",
    "DEFAULT_FORCE_TOL",
    "DEFAULT_INFEASIBLE_RTOL",
    "DEFAULT_SOLVER_OPTIONS",
    "ContactSolution",
    "ContactQPError",
    "solve_contact_forces",
    "certify_solution",
    "mapped_qp_function",
    "FORMULATIONS",
]

QP_STATUSES: tuple[str, ...] = ("ok", "no_contact", "failed", "infeasible")
DEFAULT_EPS: float = 1e-4
#: Certified bound (N) on the error of a frame's stacked contact forces for status 'ok'.
DEFAULT_FORCE_TOL: float = 0.1
DEFAULT_INFEASIBLE_RTOL: float = 0.1
#: Plugin options used when ``solver_options`` is None. OSQP's defaults (1e-3) are not
#: accurate enough for this problem (see module docstring); these pass the checks.
DEFAULT_SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {},
    "qpoases": {"printLevel": "none"},
    "osqp": {
        "osqp": {
            "eps_abs": 1e-10,
            "eps_rel": 1e-10,
            "polish": True,
            "polish_refine_iter": 10,
            "max_iter": 100000,
            "verbose": False,
        }
    },
}
_STATUS_DTYPE = "<U10"


class ContactQPError(ValueError):
    """Invalid input to the contact QP (shapes, non-finite values, options)."""


@dataclass(frozen=True)
class ContactSolution:
    """Per-frame contact forces and their diagnostics (T frames, C candidate contacts).

    Attributes
    ----------
    forces : ndarray, shape (T, C, 3)
        Ground reaction force (N, world axes) at each contact point; 0 for inactive
        contacts, NaN in every contact of a ``'failed'`` frame.
    lam : ndarray, shape (T, C, K)
        Pyramid coefficients (N), ``forces[t, c] = B @ lam[t, c]``; 0 for inactive contacts,
        NaN for failed frames.
    status : ndarray of str, shape (T,)
        One of ``'ok'``, ``'no_contact'``, ``'failed'``, ``'infeasible'`` (module docstring).
    residual : ndarray, shape (T, 6)
        ``W - G lam`` (N, N·m): the part of the root wrench the contacts do not supply; equal
        to ``W`` without contact, NaN for failed frames.
    objective : ndarray, shape (T,)
        ``||W - G lam||^2 + eps ||lam||^2`` at the returned coefficients; NaN when failed.
    force_error_bound : ndarray, shape (T,)
        Certified upper bound (N) on the 2-norm of the error of the frame's stacked contact
        forces with respect to the exact QP optimum; 0 without contact.
    n_active : ndarray of int, shape (T,)
        Number of active contacts.
    """

    forces: NDArray[np.float64]
    lam: NDArray[np.float64]
    status: NDArray[np.str_]
    residual: NDArray[np.float64]
    objective: NDArray[np.float64]
    force_error_bound: NDArray[np.float64]
    n_active: NDArray[np.int64]


_FUNCTION_CACHE: dict[tuple, ca.Function] = {}
_CACHE_LOCK = threading.Lock()
#: Formulations of :func:`mapped_qp_function` ('auto' resolves to one of them per basis).
FORMULATIONS: tuple[str, ...] = ("general", "reduced")
#: Sign pairs (s1, s2) of the reduced four-sided pyramid's faces
#: ``mu lam_n - s1 d1 - s2 d2 >= 0``, in row order per contact.
_FACE_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])


def _reduced_applies(basis: PyramidBasis) -> bool:
    """True when the pyramid is ``[n, t1, t2, -t1, -t2]`` (the exact 3 n reduction holds)."""
    directions = basis.directions
    return directions.shape[1] == 5 and bool(
        np.array_equal(directions[:, 3:5], -directions[:, 1:3])
    )


def _resolve_formulation(formulation: str, basis: PyramidBasis) -> str:
    if formulation == "auto":
        return "reduced" if _reduced_applies(basis) else "general"
    if formulation not in FORMULATIONS:
        raise ContactQPError(
            f"formulation must be 'auto', 'general' or 'reduced', got {formulation!r}"
        )
    if formulation == "reduced" and not _reduced_applies(basis):
        raise ContactQPError(
            "the reduced formulation needs the 4-sided pyramid [n, t1, t2, -t1, -t2], "
            f"got {basis.directions.shape[1] - 1} sides"
        )
    return formulation


@contextlib.contextmanager
def _quiet(solver: str) -> Iterator[None]:
    """Discard CasADi's Python-side output while qpOASES may print its banner."""
    if solver != "qpoases":
        yield
        return
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def _resolve_solver_options(solver: str, solver_options: Mapping[str, Any] | None) -> dict:
    if not isinstance(solver, str) or not ca.has_conic(solver):
        raise ContactQPError(
            f"QP solver {solver!r} is not a CasADi conic plugin available here "
            "(e.g. 'daqp', 'osqp', 'qpoases', 'proxqp')"
        )
    if solver_options is None:
        options = json.loads(json.dumps(DEFAULT_SOLVER_OPTIONS.get(solver, {})))
    else:
        options = dict(solver_options)
    # Failures must come back as numbers for the per-frame certificate, not abort the batch.
    options["error_on_fail"] = False
    if solver == "osqp":
        options.setdefault("osqp", {})
        options["osqp"] = {"verbose": False, **options["osqp"]}
    return options


def mapped_qp_function(
    n_contacts: int,
    basis: PyramidBasis,
    eps: float,
    solver: str,
    solver_options: Mapping[str, Any] | None,
    batch: int,
    threads: int,
    formulation: str = "general",
) -> ca.Function:
    """CasADi Function solving ``batch`` contact QPs with ``n_contacts`` contacts at once.

    Built once per argument set and cached. With ``formulation='general'`` the underlying
    single-frame Function maps ``(G (6, K n), W (6, 1)) -> (lam (K n, 1), lam_a (n, 1),
    lam_x (K n, 1))`` with ``H = 2 (G^T G + eps I)`` and ``g = -2 G^T W`` formed inside it;
    the pyramid rows ``A`` and the bounds are constants. ``lam_a``/``lam_x`` are CasADi's
    multipliers (``H lam + g + A^T lam_a + lam_x = 0``, negative at active lower bounds).
    With ``formulation='reduced'`` (4-sided pyramids only, module docstring) it maps
    ``(G' (6, 3 n), W) -> (x (3 n, 1), lam_a (4 n, 1), lam_x (3 n, 1))``, ``x_c = (lam_n,
    d1, d2)``, ``G'`` the ``n, t1, t2`` columns of each contact's block of ``G``; the faces
    of contact c are rows ``4 c .. 4 c + 3`` in the order of ``_FACE_SIGNS``.

    Parameters
    ----------
    n_contacts : int
        Number of active contacts n >= 1.
    basis : PyramidBasis
        Friction pyramid (from :func:`contacts.pyramid_basis`).
    eps : float
        Regularisation weight, > 0.
    solver : str
        CasADi conic plugin name.
    solver_options : mapping or None
        Options for ``ca.conic`` (None: :data:`DEFAULT_SOLVER_OPTIONS`).
    batch : int
        Frames per mapped call.
    threads : int
        Threads used by ``Function.map(batch, 'thread', threads)``.
    formulation : {'general', 'reduced', 'auto'}, default 'general'
        Problem the Function solves; 'auto' picks 'reduced' when the basis allows it.

    Returns
    -------
    casadi.Function
        Inputs ``G`` (6, V batch) horizontally stacked, ``W`` (6, batch); outputs
        ``lam`` (V, batch), ``lam_a`` (R, batch), ``lam_x`` (V, batch); ``V = K n``,
        ``R = n`` (general) or ``V = 3 n``, ``R = 4 n`` (reduced).
    """
    options = _resolve_solver_options(solver, solver_options)
    formulation = _resolve_formulation(formulation, basis)
    n_coeffs = basis.directions.shape[1]
    key = (
        int(n_contacts),
        n_coeffs,
        float(basis.mu),
        float(eps),
        solver,
        json.dumps(options, sort_keys=True, default=str),
        int(batch),
        int(threads),
        formulation,
    )
    with _CACHE_LOCK:
        cached = _FUNCTION_CACHE.get(key)
    if cached is not None:
        return cached

    if formulation == "reduced":
        n_vars = 3 * n_contacts
        n_rows = 4 * n_contacts
        # Face 4 c + k of contact c: mu lam_n - s1 d1 - s2 d2 >= 0.
        rows = np.repeat(np.arange(n_rows), 3)
        cols = (3 * np.repeat(np.arange(n_contacts), 4)[:, None] + np.arange(3)).reshape(-1)
        face_rows = np.column_stack([np.full(4, basis.mu), -_FACE_SIGNS])
        values = np.tile(face_rows, (n_contacts, 1)).reshape(-1)
        lower_x = np.tile([0.0, -np.inf, -np.inf], n_contacts)
    else:
        n_vars = n_coeffs * n_contacts
        n_rows = n_contacts
        rows = np.repeat(np.arange(n_contacts), n_coeffs)
        cols = np.arange(n_vars)
        values = np.tile(basis.friction_row, n_contacts)
        lower_x = np.zeros(n_vars)
    a_sparsity = ca.Sparsity.triplet(n_rows, n_vars, rows.tolist(), cols.tolist())
    h_sparsity = ca.Sparsity.dense(n_vars, n_vars)
    try:
        with _quiet(solver):
            qp = ca.conic(
                f"contact_qp_{solver}_{formulation}_{n_contacts}",
                solver,
                {"h": h_sparsity, "a": a_sparsity},
                options,
            )
    except RuntimeError as error:
        raise ContactQPError(
            f"CasADi could not build the {solver!r} QP solver with options {options}: {error}"
        ) from error
    # Values placed by (row, col) in CasADi's storage order; structural zeros (mu = 0)
    # are kept, so the matrix always matches the solver's sparsity.
    dense_rows = np.zeros((n_rows, n_vars))
    dense_rows[rows, cols] = values
    storage_rows, storage_cols = a_sparsity.get_triplet()
    constraint_rows = ca.DM(a_sparsity, dense_rows[storage_rows, storage_cols])

    # Built in MX: measured faster here than an expanded SX Function for H and g, and
    # faster than passing H and g computed in NumPy (whose conversion costs more).
    jacobian = ca.MX.sym("G", 6, n_vars)
    wrench = ca.MX.sym("W", 6, 1)
    hessian = 2.0 * (ca.mtimes(jacobian.T, jacobian) + eps * ca.MX.eye(n_vars))
    gradient = -2.0 * ca.mtimes(jacobian.T, wrench)
    result = qp(
        h=hessian,
        g=gradient,
        a=constraint_rows,
        lba=0.0,
        uba=np.inf,
        lbx=lower_x,
        ubx=np.inf,
    )
    single = ca.Function(
        f"contact_forces_{formulation}_{n_contacts}",
        [jacobian, wrench],
        [result["x"], result["lam_a"], result["lam_x"]],
        ["G", "W"],
        ["lam", "lam_a", "lam_x"],
    )
    mapped = single.map(int(batch), "thread", int(threads))
    with _CACHE_LOCK:
        _FUNCTION_CACHE[key] = mapped
    return mapped


def _expand_reduced(
    x: NDArray[np.float64],
    face_multipliers: NDArray[np.float64],
    bound_multipliers: NDArray[np.float64],
    eps: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Map a reduced solution and its multipliers to the 5 n problem (module docstring).

    Parameters
    ----------
    x : ndarray, shape (T, 3 n)
        ``(lam_n, d1, d2)`` per contact (N).
    face_multipliers, bound_multipliers : ndarray, shapes (T, 4 n) and (T, 3 n)
        CasADi's ``lam_a``, ``lam_x`` of the reduced QP (negative at active lower bounds).
    eps : float
        Regularisation weight.

    Returns
    -------
    lam, lam_a, lam_x : ndarray, shapes (T, 5 n), (T, n), (T, 5 n)
        Coefficients ``[n, t1, t2, -t1, -t2]`` and multipliers of the original problem in
        CasADi's convention, as the general formulation returns them. Non-finite input
        stays non-finite.
    """
    n_frames = x.shape[0]
    reduced = x.reshape(n_frames, -1, 3)
    n_contacts = reduced.shape[1]
    normal, tangential = reduced[..., 0], reduced[..., 1:]  # (T, n), (T, n, 2)
    faces = np.maximum(-face_multipliers.reshape(n_frames, n_contacts, 4), 0.0)
    lam = np.empty((n_frames, n_contacts, 5))
    lam[..., 0] = normal
    lam[..., 1:3] = np.maximum(tangential, 0.0)
    lam[..., 3:5] = np.maximum(-tangential, 0.0)
    # Face multipliers summed over the faces whose sign s_j is -1 (resp. +1), per axis j.
    on_negative = faces @ (_FACE_SIGNS < 0.0)  # (T, n, 2)
    on_positive = faces @ (_FACE_SIGNS > 0.0)
    bounds = np.empty((n_frames, n_contacts, 5))
    bounds[..., 0] = np.maximum(-bound_multipliers.reshape(n_frames, n_contacts, 3)[..., 0], 0.0)
    bounds[..., 1:3] = 2.0 * on_negative + 2.0 * eps * lam[..., 3:5]
    bounds[..., 3:5] = 2.0 * on_positive + 2.0 * eps * lam[..., 1:3]
    return (
        lam.reshape(n_frames, 5 * n_contacts),
        -faces.sum(axis=-1),
        -bounds.reshape(n_frames, 5 * n_contacts),
    )


def _solve_group(
    jacobian: NDArray[np.float64],
    wrench: NDArray[np.float64],
    n_contacts: int,
    basis: PyramidBasis,
    eps: float,
    solver: str,
    solver_options: Mapping[str, Any] | None,
    batch: int,
    threads: int,
    formulation: str = "auto",
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Solve all frames sharing one active-contact count; returns lam, lam_a, lam_x.

    ``jacobian`` is the full (T, 6, K n) contact Jacobian and the outputs are always those
    of the original problem (shapes (T, K n), (T, n), (T, K n)), whichever formulation is
    solved.
    """
    formulation = _resolve_formulation(formulation, basis)
    n_frames, _, n_vars = jacobian.shape
    if formulation == "reduced":
        solved_jacobian = jacobian.reshape(n_frames, 6, n_contacts, 5)[..., :3].reshape(
            n_frames, 6, 3 * n_contacts
        )
        n_solved, n_rows = 3 * n_contacts, 4 * n_contacts
    else:
        solved_jacobian, n_solved, n_rows = jacobian, n_vars, n_contacts
    # Small groups use a smaller power-of-two map so that padding stays below 2x.
    group_batch = int(min(batch, 1 << max(0, int(np.ceil(np.log2(max(n_frames, 1)))))))
    function = mapped_qp_function(
        n_contacts, basis, eps, solver, solver_options, group_batch, threads, formulation
    )
    lam = np.empty((n_frames, n_solved))
    lam_a = np.empty((n_frames, n_rows))
    lam_x = np.empty((n_frames, n_solved))
    # Zero-copy evaluation through CasADi's Function buffer: converting NumPy arrays to and
    # from DM element by element cost more than the QPs themselves (measured ~130 ns per
    # input and ~80 ns per output element, i.e. ~16 us/frame at 8 contacts). The buffer
    # reads raw column-major memory: G (6, batch V) column-major is the C-order array
    # (batch, V, 6), W (6, batch) is (batch, 6), and each output (R, batch) is (batch, R).
    # Padding frames (G = 0, W = 0) have the trivial solution lam = 0.
    block_g = np.zeros((group_batch, n_solved, 6))
    block_w = np.zeros((group_batch, 6))
    outputs = (
        np.empty((group_batch, n_solved)),
        np.empty((group_batch, n_rows)),
        np.empty((group_batch, n_solved)),
    )
    buffer, evaluate = function.buffer()
    buffer.set_arg(0, memoryview(block_g))
    buffer.set_arg(1, memoryview(block_w))
    for index, output in enumerate(outputs):
        buffer.set_res(index, memoryview(output))
    for start in range(0, n_frames, group_batch):
        stop = min(start + group_batch, n_frames)
        size = stop - start
        block_g[:size] = solved_jacobian[start:stop].transpose(0, 2, 1)
        block_w[:size] = wrench[start:stop]
        if size < group_batch:
            block_g[size:] = 0.0
            block_w[size:] = 0.0
        with _quiet(solver):
            evaluate()
        if buffer.ret() != 0:
            # CasADi reports a failed evaluation (where a DM call would raise): the block's
            # outputs are not to be trusted, so its frames get NaN and fail certification.
            for output in outputs:
                output.fill(np.nan)
        lam[start:stop] = outputs[0][:size]
        lam_a[start:stop] = outputs[1][:size]
        lam_x[start:stop] = outputs[2][:size]
    if formulation == "reduced":
        return _expand_reduced(lam, lam_a, lam_x, eps)
    return lam, lam_a, lam_x


def certify_solution(
    jacobian: NDArray[np.float64],
    wrench: NDArray[np.float64],
    lam: NDArray[np.float64],
    lam_a: NDArray[np.float64],
    lam_x: NDArray[np.float64],
    basis: PyramidBasis,
    eps: float,
) -> dict[str, NDArray[np.float64]]:
    """Project solver output onto the pyramids and certify it by a duality gap.

    Parameters
    ----------
    jacobian : ndarray, shape (T, 6, K n)
        Contact Jacobians of the frames' active contacts.
    wrench : ndarray, shape (T, 6)
        Root wrenches W (N, N·m).
    lam : ndarray, shape (T, K n)
        Solver primal output (N).
    lam_a, lam_x : ndarray, shapes (T, n) and (T, K n)
        Solver multipliers in CasADi's convention (negative at active lower bounds).
    basis : PyramidBasis
        Friction pyramid.
    eps : float
        Regularisation weight.

    Returns
    -------
    dict
        ``lam`` (T, K n) projected feasible coefficients; ``objective`` (T,) J at them;
        ``unconstrained_objective`` (T,) J_u; ``gap`` (T,) duality gap bound on
        ``J - J*``; ``force_error_bound`` (T,) N; ``residual`` (T, 6) ``W - G lam``.
        Non-finite solver output gives non-finite entries.

    Notes
    -----
    Weak duality for ``min 1/2 x^T H x + g^T x`` s.t. ``D x >= 0`` with any ``y >= 0``:
    ``f(x) - f* <= y^T D x + 1/2 r^T H^-1 r``, ``r = H x + g - D^T y``. ``H^-1`` is applied
    through the 6x6 system ``M = G G^T + eps I`` (push-through identity), so the cost per
    frame does not grow with the square of the number of contacts.
    """
    # Non-finite solver output is expected from failed solves; it propagates to a
    # non-finite bound and the frame's status, so numpy's warnings would only be noise.
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        return _certify(jacobian, wrench, lam, lam_a, lam_x, basis, eps)


def _certify(
    jacobian: NDArray[np.float64],
    wrench: NDArray[np.float64],
    lam: NDArray[np.float64],
    lam_a: NDArray[np.float64],
    lam_x: NDArray[np.float64],
    basis: PyramidBasis,
    eps: float,
) -> dict[str, NDArray[np.float64]]:
    n_frames, _, n_vars = jacobian.shape
    n_coeffs = basis.directions.shape[1]
    n_contacts = n_vars // n_coeffs
    mu = basis.mu

    dual_bounds = np.maximum(-lam_x, 0.0)  # (T, K n)
    dual_friction = np.maximum(-lam_a, 0.0)  # (T, n)

    # Snap onto the constraints the solver reports active (positive multiplier) when the
    # primal is within rounding of them: an active-set solver leaves ~1e-10 N there, which
    # would otherwise dominate the gap through y^T D x. Safe whatever the solver did: the
    # certificate below is evaluated on the final feasible point.
    raw = lam.reshape(n_frames, n_contacts, n_coeffs)
    snap_tol = 1e-7 * (1.0 + np.nanmax(np.abs(raw), axis=(1, 2), initial=0.0))
    coeffs = np.maximum(raw, 0.0)
    bound_active = (dual_bounds.reshape(raw.shape) > 0.0) & (
        coeffs <= snap_tol[:, None, None]
    )
    coeffs[bound_active] = 0.0
    tangential_sum = coeffs[..., 1:].sum(axis=-1)
    allowed = mu * coeffs[..., 0]
    row_active = (dual_friction > 0.0) & (
        np.abs(allowed - tangential_sum) <= snap_tol[:, None]
    )
    # Shrink tangential parts that exceed the pyramid, and put those on an active face
    # exactly on it.
    rescale = ((tangential_sum > allowed) | row_active) & (tangential_sum > 0.0)
    factor = np.where(rescale, allowed / np.where(rescale, tangential_sum, 1.0), 1.0)
    coeffs[..., 1:] *= factor[..., None]
    # An active face with no tangential part left and lam_n within rounding of 0 is the
    # apex; a degenerate active set there (e.g. the reduced formulation's four faces at
    # x = 0) may carry the multiplier on the face instead of the lam_n bound, so lam_n goes
    # to 0 too. (With mu = 0 every face is active, hence the test on lam_n itself.)
    apex = row_active & (tangential_sum == 0.0) & (coeffs[..., 0] <= snap_tol[:, None])
    coeffs[..., 0] = np.where(apex, 0.0, coeffs[..., 0])
    x = coeffs.reshape(n_frames, n_vars)
    friction_values = coeffs @ basis.friction_row  # (T, n), >= 0 up to rounding

    # Batched matmul rather than einsum: same sums, measured several times faster here.
    g_x = (jacobian @ x[..., None])[..., 0]  # G x, (T, 6)
    residual = wrench - g_x
    # Gradient of 1/2 x^T H x + g^T x, H = 2 (G^T G + eps I), g = -2 G^T W.
    gradient = (-2.0 * (residual[:, None, :] @ jacobian)[:, 0] + 2.0 * eps * x).reshape(
        n_frames, n_contacts, n_coeffs
    )
    row = basis.friction_row

    # Candidate 2: multipliers rebuilt from the primal alone, per contact. On coefficients
    # off their bound, stationarity reads gradient_i = row_i * y_friction, so y_friction is
    # their least-squares fit; with every coefficient at 0 the smallest y_friction that
    # keeps the bound multipliers non-negative is taken.
    off_bound = coeffs > snap_tol[:, None, None]
    weights = off_bound * row
    denominator = np.einsum("tck,k->tc", weights, row)
    fitted = np.einsum("tck,tck->tc", weights, gradient) / np.where(
        denominator > 0.0, denominator, 1.0
    )
    lowest = np.max(-gradient[..., 1:], axis=-1)
    estimated_friction = np.maximum(np.where(denominator > 0.0, fitted, lowest), 0.0)
    estimated_bounds = np.maximum(gradient - row * estimated_friction[..., None], 0.0)

    gram = jacobian @ jacobian.transpose(0, 2, 1) + eps * np.eye(6)
    candidates = (
        (dual_bounds.reshape(coeffs.shape), dual_friction),
        (estimated_bounds, estimated_friction),
    )
    stationarity = [
        (gradient - y_bounds - row * y_friction[..., None]).reshape(n_frames, n_vars)
        for y_bounds, y_friction in candidates
    ]
    # |y_i (D x)_i| rather than y_i (D x)_i: rounding makes some (D x)_i ~ -1e-16 |x|, and
    # the bound must stay an upper bound.
    complementarity = [
        np.abs(y_bounds * coeffs).sum(axis=(1, 2)) + np.abs(y_friction * friction_values).sum(axis=1)
        for y_bounds, y_friction in candidates
    ]
    g_r = [(jacobian @ r[..., None])[..., 0] for r in stationarity]
    solved = np.linalg.solve(gram, np.stack([wrench, *g_r], axis=-1))  # (T, 6, 3)
    gaps = []
    for index, r in enumerate(stationarity):
        # r^T H^-1 r = (|r|^2 - (G r)^T M^-1 (G r)) / (2 eps), M = G G^T + eps I.
        r_h_r = (
            np.einsum("ti,ti->t", r, r) - np.einsum("ti,ti->t", g_r[index], solved[..., 1 + index])
        ) / (2.0 * eps)
        gaps.append(complementarity[index] + 0.5 * np.maximum(r_h_r, 0.0))
    gap = np.fmin(gaps[0], gaps[1])
    objective = np.einsum("ti,ti->t", residual, residual) + eps * np.einsum("ti,ti->t", x, x)
    unconstrained = eps * np.einsum("ti,ti->t", wrench, solved[..., 0])
    basis_norm = np.linalg.norm(basis.directions, ord=2)
    # Allowance for rounding in x itself (~1e-16 relative, amplified by conditioning).
    rounding = 1e-11 * (1.0 + np.abs(x).max(axis=1, initial=0.0))
    force_error_bound = basis_norm * np.sqrt(gap / eps) + rounding
    return {
        "lam": x,
        "objective": objective,
        "unconstrained_objective": unconstrained,
        "gap": gap,
        "force_error_bound": force_error_bound,
        "residual": residual,
    }


def _validate(
    root_wrench: NDArray[np.float64],
    contact_points: NDArray[np.float64],
    root_position: NDArray[np.float64],
    active: NDArray[np.bool_],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    wrench = np.asarray(root_wrench, dtype=np.float64)
    points = np.asarray(contact_points, dtype=np.float64)
    root = np.asarray(root_position, dtype=np.float64)
    active_mask = np.asarray(active)
    if wrench.ndim != 2 or wrench.shape[1] != 6:
        raise ContactQPError(f"root_wrench must have shape (T, 6), got {wrench.shape}")
    n_frames = wrench.shape[0]
    if points.ndim != 3 or points.shape[0] != n_frames or points.shape[2] != 3:
        raise ContactQPError(
            f"contact_points must have shape ({n_frames}, C, 3), got {points.shape}"
        )
    if root.shape != (n_frames, 3):
        raise ContactQPError(f"root_position must have shape ({n_frames}, 3), got {root.shape}")
    if active_mask.dtype != np.bool_ or active_mask.shape != points.shape[:2]:
        raise ContactQPError(
            f"active must be a bool array of shape {points.shape[:2]}, "
            f"got {active_mask.dtype} {active_mask.shape}"
        )
    frame_has_contact = active_mask.any(axis=1)
    bad = ~np.all(np.isfinite(wrench), axis=1)
    bad |= frame_has_contact & ~np.all(np.isfinite(root), axis=1)
    bad |= np.any(active_mask & ~np.all(np.isfinite(points), axis=2), axis=1)
    if bad.any():
        frames = np.flatnonzero(bad)
        raise ContactQPError(
            f"non-finite root wrench, root position or active contact point in "
            f"{frames.size} frame(s), first at frame {frames[0]}"
        )
    return wrench, points, root, active_mask


def solve_contact_forces(
    root_wrench: NDArray[np.float64],
    contact_points: NDArray[np.float64],
    root_position: NDArray[np.float64],
    active: NDArray[np.bool_],
    mu: float = 1.0,
    sides: int = 4,
    eps: float = DEFAULT_EPS,
    solver: str = "daqp",
    solver_options: Mapping[str, Any] | None = None,
    batch: int = 1024,
    threads: int = 2,
    force_tol: float = DEFAULT_FORCE_TOL,
    infeasible_rtol: float = DEFAULT_INFEASIBLE_RTOL,
) -> ContactSolution:
    """Friction-pyramid contact forces that best supply each frame's root wrench.

    Frames are grouped by their number of active contacts n; each group is solved by one
    mapped CasADi QP Function (module docstring), then certified frame by frame. With
    ``sides = 4`` the QP is solved in its exact 3 n-variable form (same solution, about
    twice as fast); the certificate is always that of the problem stated here.

    Parameters
    ----------
    root_wrench : ndarray, shape (T, 6)
        Net external wrench the body needs (N, N·m): force, then moment about the root
        joint origin, world axes (RNEA's root row).
    contact_points : ndarray, shape (T, C, 3)
        World positions (m) of the C candidate contact points. Non-finite values are
        allowed only where the contact is inactive.
    root_position : ndarray, shape (T, 3)
        World position (m) of the root joint origin.
    active : ndarray of bool, shape (T, C)
        Contact flags (e.g. :func:`contacts.detect_contacts`).
    mu : float, default 1.0
        Friction coefficient.
    sides : int, default 4
        Pyramid sides.
    eps : float, default 1e-4
        Regularisation weight (module docstring), > 0.
    solver : str, default 'daqp'
        CasADi conic plugin.
    solver_options : mapping or None
        ``ca.conic`` options; None uses :data:`DEFAULT_SOLVER_OPTIONS` for the solver.
        ``error_on_fail`` is always set to False (failures are caught by the certificate).
    batch : int, default 1024
        Frames per mapped call (upper bound; small groups use a smaller map).
    threads : int, default 2
        Threads of the mapped evaluation.
    force_tol : float, default 0.1
        Largest certified force error bound (N) accepted as solved: about 1e-4 of a body
        weight, negligible against mocap force errors, yet it rejects the 1-400 N errors that
        loosely converged solvers (OSQP at its defaults) return while reporting success. The
        bound comes from a duality gap, which rounding alone keeps near 1e-13 ||W||^2: on the
        demo squat (8 contacts, 785 N) daqp's exact solutions got bounds of 0.01-0.025 N, so
        the first default of 0.01 N rejected correct frames.
    infeasible_rtol : float, default 0.1
        Relative unexplained wrench above which a solved frame is ``'infeasible'``.

    Returns
    -------
    ContactSolution
        Forces, coefficients, status, residual wrench, objective and certificate per frame.

    Raises
    ------
    ContactQPError
        (a ``ValueError``) on bad shapes, non-finite inputs in frames that need them, or
        invalid options.
    """
    return _solve_contact_forces(
        root_wrench, contact_points, root_position, active, mu, sides, eps, solver,
        solver_options, batch, threads, force_tol, infeasible_rtol, formulation="auto",
    )


def _solve_contact_forces(
    root_wrench: NDArray[np.float64],
    contact_points: NDArray[np.float64],
    root_position: NDArray[np.float64],
    active: NDArray[np.bool_],
    mu: float,
    sides: int,
    eps: float,
    solver: str,
    solver_options: Mapping[str, Any] | None,
    batch: int,
    threads: int,
    force_tol: float,
    infeasible_rtol: float,
    formulation: str,
) -> ContactSolution:
    """:func:`solve_contact_forces` with the QP formulation selectable (tests, benchmark).

    ``formulation`` is 'auto' (reduced for 4-sided pyramids), 'general' or 'reduced';
    both formulations have the same solution (module docstring).
    """
    wrench, points, root, active_mask = _validate(
        root_wrench, contact_points, root_position, active
    )
    if not (np.isfinite(eps) and eps > 0.0):
        raise ContactQPError(f"eps must be finite and > 0 (it makes the QP strictly convex), got {eps}")
    if int(batch) < 1 or int(threads) < 1:
        raise ContactQPError(f"batch and threads must be >= 1, got {batch}, {threads}")
    if not (force_tol > 0.0 and infeasible_rtol >= 0.0):
        raise ContactQPError(
            f"force_tol must be > 0 and infeasible_rtol >= 0, got {force_tol}, {infeasible_rtol}"
        )
    basis = pyramid_basis(mu, sides)
    # Validate even if no frame has contact.
    _resolve_solver_options(solver, solver_options)
    formulation = _resolve_formulation(formulation, basis)

    n_frames, n_candidates = active_mask.shape
    n_coeffs = basis.directions.shape[1]
    n_active = active_mask.sum(axis=1).astype(np.int64)
    # Active contacts first, in their original order, for every frame.
    order = np.argsort(~active_mask, axis=1, kind="stable")

    forces = np.zeros((n_frames, n_candidates, 3))
    lam_out = np.zeros((n_frames, n_candidates, n_coeffs))
    status = np.full(n_frames, "no_contact", dtype=_STATUS_DTYPE)
    residual = wrench.copy()
    objective = np.einsum("ti,ti->t", wrench, wrench)
    force_error_bound = np.zeros(n_frames)

    for n_contacts in np.unique(n_active[n_active > 0]):
        frames = np.flatnonzero(n_active == n_contacts)
        contact_index = order[frames, :n_contacts]  # (F, n)
        jacobian = contact_jacobian(
            points[frames[:, None], contact_index], root[frames], basis
        )
        raw_lam, lam_a, lam_x = _solve_group(
            jacobian, wrench[frames], int(n_contacts), basis, eps, solver,
            solver_options, int(batch), int(threads), formulation,
        )
        cert = certify_solution(jacobian, wrench[frames], raw_lam, lam_a, lam_x, basis, eps)
        objective_floor = cert["unconstrained_objective"] * (1.0 - 1e-9) - 1e-12
        solved = (
            np.isfinite(cert["force_error_bound"])
            & np.isfinite(cert["objective"])
            & (cert["force_error_bound"] <= force_tol)
            & (cert["objective"] >= objective_floor)
        )
        misfit = np.linalg.norm(cert["residual"], axis=1)
        unexplained = misfit > infeasible_rtol * np.linalg.norm(wrench[frames], axis=1)
        group_status = np.where(solved, np.where(unexplained, "infeasible", "ok"), "failed")

        coeffs = cert["lam"].reshape(frames.size, int(n_contacts), n_coeffs)
        coeffs[~solved] = np.nan
        lam_out[frames[:, None], contact_index] = coeffs
        forces[frames[:, None], contact_index] = np.einsum(
            "ik,tck->tci", basis.directions, coeffs
        )
        forces[frames[~solved]] = np.nan
        lam_out[frames[~solved]] = np.nan
        group_residual = cert["residual"].copy()
        group_residual[~solved] = np.nan
        residual[frames] = group_residual
        objective[frames] = np.where(solved, cert["objective"], np.nan)
        force_error_bound[frames] = cert["force_error_bound"]
        status[frames] = group_status

    return ContactSolution(
        forces=forces,
        lam=lam_out,
        status=status,
        residual=residual,
        objective=objective,
        force_error_bound=force_error_bound,
        n_active=n_active,
    )
