"""Read and write Biovision Hierarchy (BVH) motion files.

BVH is the format of CMU, SFU, LAFAN1, Bandai-Namco and most open mocap corpora. A file has a
``HIERARCHY`` (joints with ``OFFSET`` and ``CHANNELS``, ``End Site`` tips) and a ``MOTION``
block (one line of channel values per frame). Rotation channels are intrinsic Euler angles in
degrees, applied in the order they are listed (``Zrotation Yrotation Xrotation`` is
R = Rz·Ry·Rx), which is SciPy's upper-case ``from_euler("ZYX", ...)``.

On reading, lengths are multiplied by the corpus ``length_unit`` (m per file unit) and the
file's up axis is turned onto +Z by one fixed world rotation C, applied as a change of basis to
every offset and rotation (r' = C r Cᵀ), so forward kinematics of the result equals C times
forward kinematics of the file.

Over 400 lines: the reader and the writer of the format stay together (one set of channel and
axis conventions; the tests write files and read them back).
"""

from __future__ import annotations

import io
import re
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from torquelimits.core.rotations import conjugate_cf, matrix_cf, multiply_cf
from torquelimits.core.motion import Motion, MotionError, Skeleton, file_motion

#: World rotations taking a file's up axis onto +Z (Y-up: +90° about X maps y -> z).
UP_AXIS_TO_Z = {
    "z": np.eye(3),
    "y": Rotation.from_euler("x", 90, degrees=True).as_matrix(),
}

_ROTATION_CHANNELS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
#: Largest range (m) of a non-root joint's position channels still read as a constant offset:
#: exporters that write six channels on every joint (Blender, Bandai-Namco) recompute each
#: offset per frame in single precision, ~1e-6 m of noise.
RIGID_SPREAD_M = 1e-4
#: Largest angle (rad, 1°) of a joint rotation still read as the rest pose (the identity) by
#: :func:`detect_reference_frame`.
REST_TOLERANCE_RAD = np.deg2rad(1.0)


class BVHError(MotionError):
    """A BVH file that cannot be read; the message names the file and the problem."""


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    end_offset: np.ndarray | None = None


def _up_rotation(up_axis: str, path: Path | str) -> np.ndarray:
    try:
        return UP_AXIS_TO_Z[up_axis.lower()]
    except KeyError:
        raise BVHError(f"{path}: up axis {up_axis!r} is not one of {sorted(UP_AXIS_TO_Z)}") from None


#: A joint's name is the rest of its ROOT/JOINT line up to a ``{`` (3ds Max writes names with
#: spaces, "Bip01 L Thigh").
_JOINT_LINE = re.compile(r"^[ \t]*(ROOT|JOINT)[ \t]+([^\r\n{]*[^\s{])", re.MULTILINE)


def _hierarchy_tokens(header: str) -> list[str]:
    """The HIERARCHY text as words, with each joint's name as one word even if it has spaces."""
    tokens: list[str] = []
    at = 0
    for line in _JOINT_LINE.finditer(header):
        tokens += header[at:line.start()].split() + [line[1], line[2]]
        at = line.end()
    return tokens + header[at:].split()


def _parse_hierarchy(tokens: list[str], path: Path) -> list[_Joint]:
    """Parse the HIERARCHY tokens (ending with the word MOTION) into joints."""
    joints: list[_Joint] = []
    stack: list[int] = []  # open joints; -2 marks an End Site
    i = 0

    def expect(word: str) -> None:
        nonlocal i
        if i >= len(tokens) or tokens[i] != word:
            found = tokens[i] if i < len(tokens) else "end of file"
            raise BVHError(f"{path}: broken hierarchy: expected {word!r}, found {found!r}")
        i += 1

    def read_floats(n: int) -> np.ndarray:
        nonlocal i
        try:
            values = np.array([float(t) for t in tokens[i:i + n]])
        except ValueError:
            raise BVHError(f"{path}: broken hierarchy: non-numeric value near {tokens[i:i + n]}") from None
        if len(values) != n:
            raise BVHError(f"{path}: broken hierarchy: file ends inside an OFFSET")
        i += n
        return values

    expect("HIERARCHY")
    while i < len(tokens):
        word = tokens[i]
        if word in ("ROOT", "JOINT"):
            if (word == "ROOT") != (not stack):
                raise BVHError(f"{path}: broken hierarchy: {word} at the wrong level")
            if word == "ROOT" and joints:
                raise BVHError(f"{path}: more than one ROOT; only single-skeleton files are supported")
            name = tokens[i + 1] if i + 1 < len(tokens) else ""
            i += 2
            expect("{")
            expect("OFFSET")
            offset = read_floats(3)
            expect("CHANNELS")
            try:
                n_channels = int(tokens[i])
            except (ValueError, IndexError):
                raise BVHError(f"{path}: broken hierarchy: bad channel count for joint {name!r}") from None
            channels = tokens[i + 1:i + 1 + n_channels]
            i += 1 + n_channels
            unknown = [c for c in channels if c not in _ROTATION_CHANNELS and c not in _POSITION_CHANNELS]
            if unknown or len(channels) != n_channels:
                raise BVHError(f"{path}: joint {name!r} has unknown or missing channels {unknown or channels}")
            joints.append(_Joint(name, stack[-1] if stack else -1, offset, list(channels)))
            stack.append(len(joints) - 1)
        elif word == "End":
            if not stack or stack[-1] < 0:
                raise BVHError(f"{path}: broken hierarchy: End Site outside a joint")
            i += 2  # "End Site"
            expect("{")
            expect("OFFSET")
            joints[stack[-1]].end_offset = read_floats(3)
            expect("}")
        elif word == "}":
            if not stack:
                raise BVHError(f"{path}: broken hierarchy: unmatched '}}'")
            stack.pop()
            i += 1
        elif word == "MOTION":
            break
        else:
            raise BVHError(f"{path}: broken hierarchy: unexpected {word!r}")
    if stack:
        raise BVHError(f"{path}: broken hierarchy: {len(stack)} unclosed joint block(s) before MOTION")
    if not joints:
        raise BVHError(f"{path}: no ROOT joint")
    repeated = sorted(name for name, count in Counter(j.name for j in joints).items() if count > 1)
    if repeated:
        raise BVHError(f"{path}: joint names used more than once: {repeated}; every joint needs a name of its own")
    return joints


def _parse_motion(text: str, start: int, n_channels: int, path: Path) -> tuple[np.ndarray, float, bool]:
    """Parse the MOTION block (``text`` from index ``start``, the word MOTION, on): frame values,
    frame time and whether the values are known to be finite (the fast path checks them)."""
    prefix = text[start:start + 512]  # the six header words, the whole block only if they overflow it
    header = prefix.split(None, 6)
    if len(header) == 7:
        body_at = start + len(prefix) - len(header[6])
    else:
        header = text[start:].split(None, 6)
        body_at = len(text) - len(header[6]) if len(header) > 6 else len(text)
    try:
        assert header[0] == "MOTION" and header[1] == "Frames:"
        n_frames = int(header[2])
        assert header[3] == "Frame" and header[4] == "Time:"
        frame_time = float(header[5])
    except (AssertionError, IndexError, ValueError):
        raise BVHError(f"{path}: malformed MOTION header (expected 'Frames: N' and 'Frame Time: dt')") from None
    # Fast path: pandas' C parser (docs/decisions.md) on bytes (ASCII text is its own UTF-8, offsets
    # alike), without NA detection, single-space separated if the first row is; any surprise (a row
    # too long or short, a word, NaN) falls through.
    end_of_first = text.find("\n", body_at)
    first = text[body_at:end_of_first] if end_of_first >= 0 else text[body_at:]
    single = first == first.strip() and "  " not in first and "\t" not in first
    encoded, skip = (text.encode(), body_at) if text.isascii() else (text[body_at:].encode(), 0)
    for sep in ((" ", r"\s+") if single else (r"\s+",)):
        rows = io.BytesIO(encoded)
        rows.seek(skip)
        try:
            fast = pd.read_csv(rows, sep=sep, header=None, dtype=float, engine="c",
                               na_filter=False, low_memory=False).to_numpy()
            if fast.shape == (n_frames, n_channels) and np.isfinite(fast).all():
                return fast, frame_time, True
        except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
            pass  # the exact token count below names the problem
    body = text[body_at:]
    try:
        values = np.array(body.split(), dtype=float)
    except ValueError:
        raise BVHError(f"{path}: non-numeric values in the MOTION block") from None
    if len(values) != n_frames * n_channels:
        if len(values) % n_channels == 0 and len(values) < n_frames * n_channels:
            raise BVHError(f"{path}: truncated: header says {n_frames} frames, file has {len(values) // n_channels}")
        per_line = [len(line.split()) for line in body.splitlines() if line.strip()]
        if len(values) < n_frames * n_channels and all(n == n_channels for n in per_line[:-1]):
            raise BVHError(f"{path}: truncated inside the MOTION block: header says {n_frames} frames, file has "
                           f"{len(per_line) - 1} and {per_line[-1]} of the {n_channels} values of the next")
        raise BVHError(f"{path}: wrong channel count: {len(values)} values for {n_frames} frames of "
                       f"{n_channels} channels")
    return values.reshape(n_frames, n_channels), frame_time, False


def euler_to_quaternions(angles: np.ndarray, order: str, component_first: bool = False) -> np.ndarray:
    """Quaternions (x, y, z, w) of intrinsic Euler angles, as BVH channels define them.

    Parameters
    ----------
    angles : (T, k) float, degrees, one column per axis of ``order``
    order : str of k letters from "XYZ" (e.g. "ZYX": R = Rz · Ry · Rx)

    Returns
    -------
    (T, 4) float

    Also takes ``angles`` of shape (T, n, k) (n joints with the same order) and returns
    (T, n, 4). ``component_first``: return (4, T) or (4, T, n) instead (the same numbers).
    """
    half = np.moveaxis(np.deg2rad(np.asarray(angles, dtype=float)) / 2.0, -1, 0)  # (k, ...) component first
    out = np.empty((4,) + half.shape[1:])
    _euler_cf(half, order, out)
    return out if component_first else np.ascontiguousarray(np.moveaxis(out, 0, -1))


def _euler_cf(half: np.ndarray, order: str, out: np.ndarray) -> None:
    """Write the quaternions of the half angles ``half`` (k, ...) rad, component first, into
    ``out`` (4, ...): each axis of ``order`` in turn, intrinsic (each rotation about the new axes)."""
    x, y, z, w = 0.0, 0.0, 0.0, 1.0  # the identity; broadcast to the angles' shape by the products
    for column, axis in enumerate(order):
        x, y, z, w = _times_elemental(x, y, z, w, axis, np.sin(half[column]), np.cos(half[column]))
    out[0], out[1], out[2], out[3] = x, y, z, w


def _times_elemental(x: np.ndarray, y: np.ndarray, z: np.ndarray, w: np.ndarray, axis: str, s: np.ndarray,
                     c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Components of q * e for the elemental rotation e = (s·axis, c): ``multiply_cf`` without the
    terms that are zero for e (the same values, bit for bit, at a third of the work)."""
    if axis == "X":
        return w * s + x * c, y * c + z * s, z * c - y * s, w * c - x * s
    if axis == "Y":
        return x * c - z * s, w * s + y * c, x * s + z * c, w * c - y * s
    return x * c + y * s, y * c - x * s, w * s + z * c, w * c - z * s


def detect_reference_frame(rotations: np.ndarray, root_position: np.ndarray) -> bool:
    """Whether frame 0 is a reference pose rather than part of the motion.

    Some conversions (CMU among them) prepend a T pose, the skeleton's rest pose (every local
    rotation the identity, up to a few joints). Frame 0 is called a reference pose when either

    - its change to frame 1 jumps far outside the motion's own frame-to-frame changes: more than
      5x their 99th percentile and 0.1 rad (the largest joint rotation step) or 0.05 m (root
      translation), whichever measure jumps; or
    - it is the rest pose and off the motion: at least half of the joints that rotate in the
      clip (by more than :data:`REST_TOLERANCE_RAD`) lie within that tolerance of the identity
      in frame 0, and its joint rotation step to frame 1 exceeds 1.5x the 99th percentile of
      the others and 0.1 rad.

    The first rule alone misses a T pose in a subsampled fast motion (a 4 m/s run at 30 Hz),
    whose own steps are large. The pose test of the second does not depend on the rate (real T
    poses have >= 3/4 of the rotating joints at the identity, real motion frames <= 1/7); its
    step test only tells a rest pose off the motion (T poses: >= 1.9x down to 24 Hz) from a
    clip that starts at rest on its trajectory (standing still, or moving off: <= 1x).

    Parameters
    ----------
    rotations : (T, J, 4) local quaternions (x, y, z, w)
    root_position : (T, 3) m

    Returns
    -------
    bool; False when there are too few frames to decide (T < 4).
    """
    if rotations.shape[0] < 4:
        return False
    # Component first (contiguous sweeps when ``rotations`` is a view of a (4, J, T) array, as the
    # reader's is); the sum in np.sum's order, whose signed zeros the abs removes: the same dots.
    q = np.moveaxis(np.asarray(rotations), -1, 0)
    products = q[:, 1:] * q[:, :-1]
    dots = np.abs(((products[0] + products[1]) + products[2]) + products[3]).clip(0.0, 1.0)
    angle_step = (2.0 * np.arccos(dots)).max(axis=1)  # (T-1,) rad
    root_step = np.linalg.norm(np.diff(root_position, axis=0), axis=1)  # (T-1,) m
    for step, floor in ((angle_step, 0.1), (root_step, 0.05)):
        typical = np.percentile(step[1:], 99)
        if step[0] > max(5.0 * typical, floor):
            return True
    # Angle from the identity, 2 arccos|w|, is monotone in |w|: its range needs only |w|'s.
    w = np.abs(q[3]).clip(0.0, 1.0)  # (T, J)
    angle = lambda x: 2.0 * np.arccos(x)  # noqa: E731
    rotating = angle(w.min(axis=0)) - angle(w.max(axis=0)) > REST_TOLERANCE_RAD  # (J,)
    at_rest = rotating.any() and np.mean(angle(w[0, rotating]) <= REST_TOLERANCE_RAD) >= 0.5
    return bool(at_rest and angle_step[0] > max(1.5 * np.percentile(angle_step[1:], 99), 0.1))


def read_bvh(
    path: str | Path,
    length_unit: float = 1.0,
    up_axis: str = "y",
    drop_first_frame: bool | str = "auto",
    frame_rate: float | None = None,
    clip_id: str | None = None,
    subject: str | None = None,
) -> Motion:
    """Read a BVH file into a :class:`~torquelimits.core.motion.Motion` (Z up, metres).

    Parameters
    ----------
    path : path of the ``.bvh`` file
    length_unit : float
        Metres per file length unit (CMU's common conversion: 0.0254 / 0.45 = 0.056444).
    up_axis : {"y", "z"}
        The file's vertical axis.
    drop_first_frame : bool or "auto"
        Drop frame 0 (a reference pose); "auto" decides with :func:`detect_reference_frame`.
    frame_rate : float, optional
        Overrides the file's ``Frame Time`` (Hz).
    clip_id, subject : str, optional
        Default to the file stem and to the part of the stem before the first ``_``.

    Raises
    ------
    BVHError
        When the file is missing, truncated, or has a broken hierarchy or channel count, or
        when a bone of the body translates (see :func:`_root_below_moving_joints`).

    Notes
    -----
    Position channels replace a joint's offset, the root's too. When a non-root joint's
    channels translate (a helper root above the hips, as Bandai-Namco's ``joint_Root``), the
    deepest translating joint becomes the root (``meta["root_joint"]``, ``meta["dropped_joints"]``).
    """
    path = Path(path)
    if not path.is_file():
        raise BVHError(f"{path}: file not found")
    try:
        text = path.read_text(encoding="utf-8-sig", errors="replace")  # -sig: a leading BOM (some exporters) dropped
    except OSError as exc:
        raise BVHError(f"{path}: cannot read: {exc}") from None
    if not text.strip():
        raise BVHError(f"{path}: empty file")
    if "\x00" in text[:4096] or not text.lstrip("\ufeff \t\r\n").startswith("HIERARCHY"):
        what = "binary content" if "\x00" in text[:4096] or "\ufffd" in text[:4096] else "does not start with HIERARCHY"
        raise BVHError(f"{path}: not a BVH file ({what})")
    motion_at = re.search(r"^\s*MOTION\b", text, flags=re.MULTILINE)
    if motion_at is None:
        raise BVHError(f"{path}: no MOTION block (truncated file?)")
    joints = _parse_hierarchy(_hierarchy_tokens(text[: motion_at.start()]) + ["MOTION"], path)
    n_channels = sum(len(j.channels) for j in joints)
    data, frame_time, finite = _parse_motion(text, motion_at.start(), n_channels, path)
    if frame_rate is None:
        if not np.isfinite(frame_time) or frame_time <= 0:
            raise BVHError(f"{path}: frame time {frame_time} s is not positive")
        frame_rate = 1.0 / frame_time
        # "Frame Time: .0083333" means 120 Hz: snap rates within 0.01 % of an integer.
        if abs(frame_rate - round(frame_rate)) < 1e-4 * frame_rate:
            frame_rate = float(round(frame_rate))

    up = _up_rotation(up_axis, path)
    n_frames, n_joints = data.shape[0], len(joints)
    values = data.T  # (channels, T): the parser's array is column-major, so this is a contiguous view
    offsets = np.array([j.offset for j in joints]) * length_unit
    root_position = np.tile(offsets[0], (n_frames, 1))
    # Rotations component first, frames last and contiguous, (4, J, T), through to the Motion
    # (a (T, J, 4) view of it): the canonical geometry works in this layout, and the values are
    # those of the same elementwise operations in any layout.
    rotations = np.empty((4, n_joints, n_frames))
    moving: dict[int, np.ndarray] = {}  # non-root joints whose position channels translate, (T, 3) m
    column = 0
    by_order: dict[str, list[tuple[int, list[int]]]] = {}  # Euler order -> (joint, its columns)
    for k, joint in enumerate(joints):
        cols = {name: column + n for n, name in enumerate(joint.channels)}
        column += len(joint.channels)
        if any(c in cols for c in _POSITION_CHANNELS):
            # A position channel replaces the offset, on the root too (Blender's exporter and
            # LAFAN1 write the root's rest or first-frame position as its OFFSET and absolute
            # channels; docs/decisions.md, "Skeleton families, real layouts").
            position = np.stack([data[:, cols[c]] if c in cols else np.full(n_frames, joint.offset[a])
                                 for a, c in enumerate(_POSITION_CHANNELS)], axis=1) * length_unit
            if k == 0:
                root_position = position
            elif np.ptp(position, axis=0).max() <= RIGID_SPREAD_M:
                # A position channel replaces the offset (as Blender's and Bandai-Namco's files
                # mean it); exporters that write six channels on every joint leave rounding noise.
                # Channels that stay exactly zero under a non-zero OFFSET say "no translation"
                # (the OFFSET holds), not a bone of zero length.
                if np.any(position != 0.0) or not np.any(offsets[k]):
                    offsets[k] = np.median(position, axis=0)
            else:
                moving[k] = position
        order = "".join(_ROTATION_CHANNELS[c] for c in joint.channels if c in _ROTATION_CHANNELS)
        if order:
            by_order.setdefault(order, []).append((k, [cols[c] for c in joint.channels if c in _ROTATION_CHANNELS]))
        else:
            rotations[:, k] = np.array([0.0, 0.0, 0.0, 1.0])[:, None]  # no rotation channels: the identity
    for order, entries in by_order.items():  # every joint of one Euler order at once
        ks, columns = zip(*entries)
        half = np.deg2rad(values[np.array(columns).T]) / 2.0  # (k, n, T) rad
        if list(ks) == list(range(ks[0], ks[-1] + 1)):  # a run of joints (usually all): written in place
            _euler_cf(half, order, rotations[:, ks[0]:ks[-1] + 1])
        else:
            out = np.empty((4,) + half.shape[1:])
            _euler_cf(half, order, out)
            rotations[:, list(ks)] = out
    if not finite and not np.isfinite(data).all():
        raise BVHError(f"{path}: MOTION block contains NaN or infinite values")

    meta: dict = {}
    if moving:
        joints, offsets, root_position, rotations, meta = _root_below_moving_joints(
            path, joints, offsets, root_position, rotations, moving)
    offsets[0] = 0.0  # folded into root_position
    # Change of basis onto Z up: offsets and positions rotate, rotations are conjugated
    # (q' = c q c⁻¹ for the quaternion c of the up rotation).
    offsets = offsets @ up.T
    root_position = root_position @ up.T
    c = Rotation.from_matrix(up).as_quat().reshape(4, 1, 1)  # component first, as the rotations
    turned = multiply_cf(multiply_cf(c, rotations), conjugate_cf(c))  # (4, J, T)
    rotations = turned.transpose(2, 1, 0)  # (T, J, 4)
    end_offsets = np.array([(j.end_offset if j.end_offset is not None else np.zeros(3)) for j in joints])
    end_offsets = end_offsets * length_unit @ up.T

    drop = (detect_reference_frame(rotations, root_position) if drop_first_frame == "auto"
            else bool(drop_first_frame))
    if drop:
        rotations, root_position = rotations[1:], root_position[1:]
    skeleton = Skeleton(tuple(j.name for j in joints), np.array([j.parent for j in joints]), offsets, end_offsets)
    return file_motion(path, skeleton, root_position, rotations, frame_rate, clip_id, subject,
                       default_subject=path.stem.split("_")[0], meta={"dropped_reference_frame": drop, **meta})


def _root_below_moving_joints(path: Path, joints: list[_Joint], offsets: np.ndarray, root_position: np.ndarray,
                              rotations: np.ndarray, moving: dict[int, np.ndarray]
                              ) -> tuple[list[_Joint], np.ndarray, np.ndarray, np.ndarray, dict]:
    """Make the deepest translating joint the root, composing the joints above it.

    Game and dataset rigs put a helper root on the floor above the pelvis and translate both
    (Bandai-Namco's ``joint_Root`` above ``Hips``, an engine's ``root`` bone above ``pelvis``).
    Translating joints must form one chain straight below the root; the world pose of the
    deepest one becomes the root pose, and the joints that are not below it (the helper root,
    its other helper children) are dropped: they carry no body.

    Parameters
    ----------
    joints : the file's joints, topological order
    offsets : (J, 3) m, file axes
    root_position : (T, 3) m, the file root's position
    rotations : (4, J, T) local unit quaternions, component first
    moving : joint index -> (T, 3) m, its translation in its parent's frame per frame

    Returns
    -------
    joints, offsets, root_position, rotations of the re-rooted skeleton, and the reader's
    ``meta`` entry ``{"root_joint": new root, "dropped_joints": [names]}``.

    Raises
    ------
    BVHError
        A translating joint below a joint that does not translate (a stretching bone, which
        rigid-body dynamics cannot take), or translating joints on two branches.
    """
    for k, position in moving.items():
        parent = joints[k].parent
        if parent != 0 and parent not in moving:
            spread = float(np.ptp(position, axis=0).max())
            raise BVHError(f"{path}: joint {joints[k].name!r} moves by {spread:.3g} m relative to its parent "
                           f"{joints[parent].name!r}; only the root and joints straight below it may translate "
                           "(a helper root above the hips), not the bones of the body")
    new_root = max(moving)  # topological order: the deepest of one chain has the largest index
    chain = [new_root]
    while chain[-1] != 0:
        chain.append(joints[chain[-1]].parent)
    chain.reverse()
    if set(moving) - set(chain):
        names = sorted(joints[k].name for k in moving)
        raise BVHError(f"{path}: joints {names} translate on separate branches; only one chain straight below "
                       "the root may translate")
    position, orientation = root_position.T, rotations[:, 0]
    for k in chain[1:]:
        step = moving[k].T  # (3, T), in the parent's frame
        r = matrix_cf(orientation)  # (3, 3, T)
        position = position + (r[:, 0] * step[0] + r[:, 1] * step[1] + r[:, 2] * step[2])
        orientation = multiply_cf(orientation, rotations[:, k])
    below = [False] * len(joints)  # in the new root's subtree; parents come first (topological order)
    for k, joint in enumerate(joints):
        below[k] = k == new_root or (joint.parent >= 0 and below[joint.parent])
    keep = [k for k in range(len(joints)) if below[k]]
    index = {k: n for n, k in enumerate(keep)}
    kept = [_Joint(joints[k].name, index.get(joints[k].parent, -1) if k != new_root else -1, joints[k].offset,
                   joints[k].channels, joints[k].end_offset) for k in keep]
    out = rotations[:, keep]
    out[:, 0] = orientation
    dropped = [j.name for k, j in enumerate(joints) if k not in index]
    return kept, offsets[keep], np.ascontiguousarray(position.T), out, {"root_joint": joints[new_root].name,
                                                                          "dropped_joints": dropped}



def write_bvh(
    motion: Motion,
    path: str | Path,
    length_unit: float = 1.0,
    up_axis: str = "y",
    channel_order: str = "ZYX",
    decimals: int = 10,
    joint_channel_orders: dict[str, str] | None = None,
    position_channels_everywhere: bool = False,
    joint_positions: dict[str, np.ndarray] | None = None,
) -> None:
    """Write a motion as BVH: root with 6 channels, every other joint 3 rotation channels
    (or 6, constant positions, with ``position_channels_everywhere``, as Bandai-Namco does;
    translating ones for the joints in ``joint_positions``).

    Parameters
    ----------
    motion : Motion in the internal convention (Z up, metres)
    path : output file
    length_unit : float
        Metres per file unit (the file's lengths are metres / length_unit).
    up_axis : {"y", "z"}
    channel_order : str
        Euler order of the rotation channels, e.g. "ZYX" (CMU) or "XYZ".
    decimals : int
        Digits after the decimal point; 10 keeps a round trip within 1e-9 m.
    joint_channel_orders : joint name -> Euler order for joints that differ from ``channel_order``
    position_channels_everywhere : bool
    joint_positions : joint name -> (T, 3) m, the joint's translation in its parent's frame per
        frame (Z up), written in its position channels (a helper root's child that translates)
    """
    joint_positions = joint_positions or {}
    orders = {name: (joint_channel_orders or {}).get(name, channel_order).upper() for name in motion.skeleton.names}
    for joint_order in orders.values():
        if sorted(joint_order) != ["X", "Y", "Z"]:
            raise ValueError(f"channel order {joint_order!r} is not a permutation of XYZ")
    up = _up_rotation(up_axis, path)
    skeleton = motion.skeleton
    offsets = skeleton.offsets @ up / length_unit  # inverse change of basis: v_file = Cᵀ v
    end_offsets = skeleton.end_offsets @ up / length_unit
    fmt = f"{{:.{decimals}f}}"

    lines = ["HIERARCHY"]
    depth_of = {}

    def write_joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        depth_of[j] = depth
        kind = "ROOT" if j == 0 else "JOINT"
        lines.append(f"{pad}{kind} {skeleton.names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET " + " ".join(fmt.format(v) for v in offsets[j]))
        rot_channels = " ".join(f"{a}rotation" for a in orders[skeleton.names[j]])
        if j == 0 or position_channels_everywhere or skeleton.names[j] in joint_positions:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            lines.append(f"{pad}\tCHANNELS 3 {rot_channels}")
        children = skeleton.children(j)
        for c in children:
            write_joint(c, depth + 1)
        if not children:
            lines.append(f"{pad}\tEnd Site")
            lines.append(f"{pad}\t{{")
            lines.append(f"{pad}\t\tOFFSET " + " ".join(fmt.format(v) for v in end_offsets[j]))
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    write_joint(0, 0)
    order_in_file = [j for j in depth_of]  # depth-first order of the channels
    n_frames, n_joints = motion.n_frames, skeleton.n_joints
    local = Rotation.from_quat(motion.rotations.reshape(-1, 4)).as_matrix().reshape(n_frames, n_joints, 3, 3)
    local_file = up.T @ local @ up
    euler = np.empty((n_frames, n_joints, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock: angles still give the same rotation
        for j, name in enumerate(skeleton.names):
            euler[:, j] = Rotation.from_matrix(local_file[:, j]).as_euler(orders[name], degrees=True)
    root_file = motion.root_position @ up / length_unit  # absolute: the channels replace the OFFSET
    columns = [root_file]
    for j in order_in_file:
        if j and skeleton.names[j] in joint_positions:
            columns.append(np.asarray(joint_positions[skeleton.names[j]]) @ up / length_unit)
        elif j and position_channels_everywhere:
            columns.append(np.tile(offsets[j], (n_frames, 1)))
        columns.append(euler[:, j])
    table = np.concatenate(columns, axis=1)
    lines.append("MOTION")
    lines.append(f"Frames: {n_frames}")
    lines.append(f"Frame Time: {1.0 / motion.frame_rate:.10f}")
    row_fmt = " ".join([fmt] * table.shape[1])
    lines.extend(row_fmt.format(*row) for row in table)
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
