"""Mocap torques against a published strength model: walking never needs more knee extension
torque than a young man can produce at the same angle and speed.

Reference: Anderson, Madigan and Nussbaum 2007, "Maximum voluntary joint torque as a function of
joint angle and angular velocity", J. Biomech. 40(14):3105-3113, Table 3 (young males), read
through the shipped model ``torquelimits.package.anderson2007`` (its coefficients are checked
against ``../shared/reference/anderson2007_table3.csv`` in test_anderson2007.py). Walking uses
a fraction of maximal strength
(early-stance knee extensor moments of ~0.5-1 N·m/kg against a maximal ~2.5-3 N·m/kg), so the
check is one-sided but can fail: a sign error in the torque, the flexion axis or the velocity,
or torques inflated by a wrong body model or contact forces, breaks it.
"""

from __future__ import annotations

import numpy as np

from torquelimits.dynamics.samples import samples_table
from torquelimits.limits.coordinates import anatomical_hinge_coordinates, flexion_axis
from torquelimits.package.anderson2007 import hard_limits


def test_walking_knee_extension_torque_is_below_maximal_voluntary_torque(shared_dir, cmu_walk_dynamics):
    motion, body, result = cmu_walk_dynamics
    samples = samples_table(motion, result, "cmu").to_pandas()
    knee = samples[(samples.joint == "knee_left") & (samples.qp_status == "ok")]
    rotvec = knee[["rot_x", "rot_y", "rot_z"]].to_numpy()
    axis = flexion_axis(rotvec, "knee_left")
    # Anatomical flexion (0 = straight leg), as Anderson's knee angle.
    angle, velocity, torque = anatomical_hinge_coordinates(
        rotvec, knee[["omega_x", "omega_y", "omega_z"]].to_numpy(), knee[["tau_x", "tau_y", "tau_z"]].to_numpy(),
        "knee_left", axis)
    assert 0.9 < np.ptp(angle) < 1.5, "walking knee flexion spans about 60-70 degrees"
    extending = torque < 0  # extension torque is negative in the package's convention
    # Knee extension is concentric while the knee extends (flexion velocity < 0). Anderson
    # measured up to ~2.6 rad/s concentric and ~1.3 rad/s eccentric: compare only there.
    omega_conc = -velocity
    measured = extending & (omega_conc > -1.3) & (omega_conc < 2.6) & (angle > 0.0) & (angle < 1.75)
    assert measured.sum() > 30
    # The knee's lower limit is its extension torque, concentric while the flexion velocity is < 0.
    lower, _ = hard_limits("knee", angle[measured], velocity[measured], body.total_mass, body.height, "male")
    capacity = -lower
    demand = -torque[measured]
    assert np.all(demand < capacity), f"max demand/capacity {np.max(demand / capacity):.2f}"
    # ... and walking does use a real share of it (early stance): at least 10 % at its peak.
    assert np.max(demand / capacity) > 0.1
