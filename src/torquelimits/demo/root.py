"""The root trajectory of a demo clip from its contacts: pinned stance points, ballistic flight."""

from __future__ import annotations

import numpy as np

from torquelimits.demo.skeleton import GRAVITY, DemoCorpusError


class RootSolver:
    """Builds the root trajectory phase by phase (a loop over phases, vectorised over frames).

    A *pin* phase keeps one contact point fixed in the world: root = anchor - c(t). A *flight*
    phase is ballistic from the previous phase's position and velocity at its first frame.
    """

    def __init__(self, n_frames: int, dt: float):
        self.n, self.dt = n_frames, dt
        self.root = np.full((n_frames, 3), np.nan)
        self.phases: list[tuple[str, int, int, str | None]] = []
        self._formula = None  # callable: frame indices -> (k, 3) root positions

    def position(self, frames: np.ndarray) -> np.ndarray:
        """Root positions (k, 3), m, of the latest phase's formula at ``frames`` (k,), also past its end."""
        if self._formula is None:
            raise DemoCorpusError("no phase has been added yet")
        return self._formula(np.asarray(frames))

    def _velocity(self, frame: int) -> np.ndarray:
        # Velocity of the previous phase's formula at `frame` by a central difference.
        lo, hi = max(frame - 1, 0), min(frame + 1, self.n - 1)
        p = self._formula(np.array([lo, hi]))
        return (p[1] - p[0]) / ((hi - lo) * self.dt)

    def pin(self, start: int, stop: int, c: np.ndarray, point: str) -> None:
        """Pin contact point ``c`` (T, 3, relative to root) over frames [start, stop)."""
        if self._formula is None:
            anchor = np.array([c[start, 0], c[start, 1], 0.0])  # root starts above the origin
        else:
            anchor = self._formula(np.array([start]))[0] + c[start]
        self._formula = lambda idx: anchor - c[idx]
        idx = np.arange(start, stop)
        self.root[idx] = self._formula(idx)
        self.phases.append(("pin", start, stop, point))

    def flight_until_touch(self, start: int, candidates: dict, earliest: int) -> tuple[int, str]:
        """Ballistic root from ``start`` until a candidate point (name -> (T, 3) relative
        position) reaches z <= 0 at a frame >= ``earliest``; returns (touchdown frame, point)."""
        if self._formula is None:
            raise DemoCorpusError("a clip cannot start in flight")
        p0 = self._formula(np.array([start]))[0]
        v0 = self._velocity(start)
        g = np.array([0.0, 0.0, -GRAVITY])

        def ballistic(idx: np.ndarray) -> np.ndarray:
            tau = (idx - start)[:, None] * self.dt
            return p0 + v0 * tau + 0.5 * g * tau ** 2

        idx = np.arange(start, self.n)
        path = ballistic(idx)
        best_frame, best_point = self.n, None
        for name, c in candidates.items():
            z = path[:, 2] + c[idx, 2]
            hits = np.flatnonzero((z <= 0.0) & (idx >= earliest))
            if len(hits) and idx[hits[0]] < best_frame:
                best_frame, best_point = int(idx[hits[0]]), name
        self._formula = ballistic
        self.root[start:best_frame] = ballistic(np.arange(start, best_frame))
        self.phases.append(("flight", start, best_frame, None))
        return best_frame, best_point

def pin_stance(solver: RootSolver, rel: dict, side: str, start: int, stop: int, pitch: np.ndarray) -> None:
    """Pin a foot over [start, stop): heel while the foot pitch is >= 0, ball once the heel is up."""
    if stop <= start:
        return
    heel_up = pitch[start:stop] < 0.0
    switch = np.flatnonzero(np.diff(heel_up.astype(int)) != 0) + 1 + start
    bounds = [start, *switch.tolist(), stop]
    for a, b in zip(bounds[:-1], bounds[1:]):
        point = f"{side}_ball" if pitch[a] < 0.0 else f"{side}_heel"
        solver.pin(a, b, rel[point], point)

