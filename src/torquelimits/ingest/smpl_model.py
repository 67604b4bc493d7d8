"""SMPL-family model files (SMPL, SMPL-H, SMPL-X), read safely.

``.npz`` files are read with ``allow_pickle=False``; the original ``.pkl`` files through a
restricted unpickler that builds only NumPy arrays, SciPy sparse matrices and plain containers,
and turns legacy chumpy arrays (``chumpy.ch.Ch``) into the NumPy array they hold, without
importing chumpy. Nothing else can be constructed, so a hostile file cannot run code. The
AMASS reader takes the skeleton from such a file, the body stage the mesh.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import numpy as np

#: Names of the first 24 SMPL joints (shared by SMPL-H and SMPL-X bodies).
SMPL_JOINTS = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
               "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
               "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
               "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand")

_REQUIRED = ("v_template", "shapedirs", "J_regressor", "weights", "f")


class SMPLModelError(ValueError):
    """An SMPL-family model file that cannot be used; the message names the file."""


class _ChumpyArray:
    """Stand-in for ``chumpy.ch.Ch``: keeps the pickled state, whose ``x`` is the array."""

    def __setstate__(self, state):
        self.state = state


class _RestrictedUnpickler(pickle.Unpickler):
    _ALLOWED = {
        ("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"), ("scipy.sparse.csc", "csc_matrix"),
        ("scipy.sparse._csc", "csc_matrix"), ("scipy.sparse.csr", "csr_matrix"),
        ("scipy.sparse._csr", "csr_matrix"), ("builtins", "object"), ("copy_reg", "_reconstructor"),
        ("copyreg", "_reconstructor"), ("__builtin__", "object"),
        # Protocol-2 pickles written by Python 3 store bytes as _codecs.encode(str, "latin1").
        ("_codecs", "encode"),
    }

    def find_class(self, module, name):
        if module.startswith("chumpy"):
            return _ChumpyArray
        if (module, name) in self._ALLOWED:
            import importlib

            return getattr(importlib.import_module(module), name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name}")


def _to_array(value):
    if isinstance(value, _ChumpyArray):
        state = value.state if isinstance(value.state, dict) else {}
        if "x" not in state:
            raise ValueError("chumpy object without an 'x' array")
        return np.asarray(state["x"])
    if hasattr(value, "toarray"):
        return value.toarray()
    return value


def load_smpl_model(path: str | Path) -> dict[str, np.ndarray]:
    """Arrays of an SMPL-family model file (``.npz`` or ``.pkl``).

    Returns
    -------
    dict with v_template (V,3) m, shapedirs (V,3,S), J_regressor (K,V), weights (V,K),
    f (F,3) int, kintree_table (2,K) int when present

    Raises
    ------
    SMPLModelError
        Missing file, unreadable or forbidden content, missing or inconsistent arrays.
    """
    path = Path(path)
    if not path.is_file():
        raise SMPLModelError(f"{path}: SMPL model file not found")
    try:
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as npz:
                raw = {k: npz[k] for k in npz.files}
        elif path.suffix == ".pkl":
            with open(path, "rb") as fh:
                raw = _RestrictedUnpickler(fh, encoding="latin1").load()
            if not isinstance(raw, dict):
                raise ValueError("the pickle does not hold a dict")
        else:
            raise ValueError(f"unknown suffix {path.suffix!r} (expected .npz or .pkl)")
        model = {k: np.asarray(_to_array(raw[k])) for k in _REQUIRED}
        if "kintree_table" in raw:
            model["kintree_table"] = np.asarray(_to_array(raw["kintree_table"])).astype(np.int64)
    except KeyError as error:
        raise SMPLModelError(f"{path}: missing array {error}") from None
    except (OSError, ValueError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile) as error:
        raise SMPLModelError(f"{path}: cannot read SMPL model ({error})") from None
    v, k = model["v_template"].shape[0], model["J_regressor"].shape[0]
    if (model["v_template"].shape != (v, 3) or model["shapedirs"].shape[:2] != (v, 3)
            or model["J_regressor"].shape != (k, v) or model["weights"].shape != (v, k)):
        raise SMPLModelError(f"{path}: inconsistent array shapes "
                             f"{ {n: a.shape for n, a in model.items()} }")
    if k < len(SMPL_JOINTS):
        raise SMPLModelError(f"{path}: {k} joints, an SMPL body needs at least {len(SMPL_JOINTS)}")
    model["f"] = model["f"].astype(np.int64)
    return model
