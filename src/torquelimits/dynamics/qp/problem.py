"""Building the mapped CasADi conic Function that solves one batch of contact QPs.

One Function per (contact count, pyramid, eps, solver, options, batch, threads,
formulation), cached; it forms ``H = 2 (G^T G + eps I)`` and ``g = -2 G^T W`` inside and is
evaluated with ``Function.map(batch, 'thread', threads)``.
"""

from __future__ import annotations

import contextlib
import io
import json
import threading
from typing import Any, Iterator, Mapping

import casadi as ca
import numpy as np

from torquelimits.dynamics.contacts import PyramidBasis
from torquelimits.dynamics.qp.reduced import FACE_SIGNS, reduced_applies

class ContactQPError(ValueError):
    """Invalid input to the contact QP (shapes, non-finite values, options)."""


#: Plugin options used when ``solver_options`` is None. OSQP's defaults (1e-3) are not
#: accurate enough for this problem (docs/decisions.md); these pass the checks.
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

_FUNCTION_CACHE: dict[tuple, ca.Function] = {}
_CACHE_LOCK = threading.Lock()
#: Formulations of :func:`mapped_qp_function` ('auto' resolves to one of them per basis).
FORMULATIONS: tuple[str, ...] = ("general", "reduced")


def resolve_formulation(formulation: str, basis: PyramidBasis) -> str:
    if formulation == "auto":
        return "reduced" if reduced_applies(basis) else "general"
    if formulation not in FORMULATIONS:
        raise ContactQPError(
            f"formulation must be 'auto', 'general' or 'reduced', got {formulation!r}"
        )
    if formulation == "reduced" and not reduced_applies(basis):
        raise ContactQPError(
            "the reduced formulation needs the 4-sided pyramid [n, t1, t2, -t1, -t2], "
            f"got {basis.directions.shape[1] - 1} sides"
        )
    return formulation


@contextlib.contextmanager
def quiet_solver(solver: str) -> Iterator[None]:
    """Discard CasADi's Python-side output while qpOASES may print its banner."""
    if solver != "qpoases":
        yield
        return
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def resolve_solver_options(solver: str, solver_options: Mapping[str, Any] | None) -> dict:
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
    n_rows_w: int = 6,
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
    of contact c are rows ``4 c .. 4 c + 3`` in the order of ``FACE_SIGNS``.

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
    n_rows_w : int, default 6
        Rows of ``G`` and ``W``: the 6 root rows, plus the weighted joint-torque rows of the
        effort split (:func:`~torquelimits.dynamics.qp.solve.solve_contact_forces`).

    Returns
    -------
    casadi.Function
        Inputs ``G`` (n_rows_w, V batch) horizontally stacked, ``W`` (n_rows_w, batch); outputs
        ``lam`` (V, batch), ``lam_a`` (R, batch), ``lam_x`` (V, batch); ``V = K n``,
        ``R = n`` (general) or ``V = 3 n``, ``R = 4 n`` (reduced).
    """
    options = resolve_solver_options(solver, solver_options)
    formulation = resolve_formulation(formulation, basis)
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
        int(n_rows_w),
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
        face_rows = np.column_stack([np.full(4, basis.mu), -FACE_SIGNS])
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
        with quiet_solver(solver):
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
    jacobian = ca.MX.sym("G", int(n_rows_w), n_vars)
    wrench = ca.MX.sym("W", int(n_rows_w), 1)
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
