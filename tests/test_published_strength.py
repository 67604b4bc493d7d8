"""Mocap torques against a published strength model: walking never needs more knee extension
torque than a young man can produce at the same angle and speed.

Reference: Anderson, Madigan and Nussbaum 2007, "Maximum voluntary joint torque as a function of
joint angle and angular velocity", J. Biomech. 40(14):3105-3113, Table 3 (young males), read
from ``../shared/reference/anderson2007_table3.csv`` (its README gives the model). The model is
written out here independently of the package. Walking uses a fraction of maximal strength
(early-stance knee extensor moments of ~0.5-1 N·m/kg against a maximal ~2.5-3 N·m/kg), so the
check is one-sided but can fail: a sign error in the torque, the flexion axis or the velocity,
or torques inflated by a wrong body model or contact forces, breaks it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from torquelimits.dynamics.samples import samples_table
from torquelimits.limits.coordinates import hinge_coordinates, orient_flexion_axis, principal_rotation_axis

G = 9.81


def anderson_active_torque(row: pd.Series, theta: np.ndarray, omega: np.ndarray, mass: float,
                           height: float) -> np.ndarray:
    """Active maximal voluntary torque (N·m, >= 0) at flexion angle theta (rad) and concentric
    velocity omega (rad/s, > 0 moving in the direction of the exertion)."""
    c1, c2, c3, c4, c5, c6 = (row[f"C{k}"] for k in range(1, 7))
    concentric = (2 * c4 * c5 + omega * (c5 - 3 * c4)) / (2 * c4 * c5 + omega * (2 * c5 - 4 * c4))
    eccentric = (2 * c4 * c5 - omega * (c5 - 3 * c4)) / (2 * c4 * c5 - omega * (2 * c5 - 4 * c4)) * (1 - c6 * omega)
    velocity_factor = np.where(omega >= 0, concentric, eccentric)
    return np.maximum(c1 * mass * G * height * np.cos(c2 * (theta - c3)) * velocity_factor, 0.0)


def test_walking_knee_extension_torque_is_below_maximal_voluntary_torque(shared_dir, cmu_walk_dynamics):
    table = pd.read_csv(shared_dir / "reference" / "anderson2007_table3.csv")
    row = table[(table.joint == "knee") & (table.direction == "extension") & (table.sex == "male")
                & (table.age_group == "18-25")].iloc[0]
    motion, body, result = cmu_walk_dynamics
    samples = samples_table(motion, result, "cmu").to_pandas()
    knee = samples[(samples.joint == "LeftLeg") & (samples.qp_status == "ok")]
    rotvec = knee[["rot_x", "rot_y", "rot_z"]].to_numpy()
    axis = orient_flexion_axis(rotvec, principal_rotation_axis(rotvec))
    angle, velocity, torque = hinge_coordinates(rotvec, knee[["omega_x", "omega_y", "omega_z"]].to_numpy(),
                                                knee[["tau_x", "tau_y", "tau_z"]].to_numpy(), axis)
    assert 0.9 < np.ptp(angle) < 1.5, "walking knee flexion spans about 60-70 degrees"
    extending = torque < 0  # extension torque is negative in the package's convention
    # Knee extension is concentric while the knee extends (flexion velocity < 0). Anderson
    # measured up to ~2.6 rad/s concentric and ~1.3 rad/s eccentric: compare only there.
    omega_conc = -velocity
    measured = extending & (omega_conc > -1.3) & (omega_conc < 2.6) & (angle > 0.0) & (angle < 1.75)
    assert measured.sum() > 30
    capacity = anderson_active_torque(row, angle[measured], omega_conc[measured], body.total_mass, body.height)
    demand = -torque[measured]
    assert np.all(demand < capacity), f"max demand/capacity {np.max(demand / capacity):.2f}"
    # ... and walking does use a real share of it (early stance): at least 10 % at its peak.
    assert np.max(demand / capacity) > 0.1
