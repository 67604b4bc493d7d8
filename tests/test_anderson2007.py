"""The shipped Anderson et al. 2007 model against the published Table 3 and its peak torques.

Anderson, Madigan and Nussbaum 2007, J. Biomech. 40(14):3105-3113. The mapping onto the
project's hinge coordinates is stated here independently of the module: knee and hip angles
are Anderson's (flexion positive), the ankle's is minus Anderson's (the project's positive
ankle direction is plantarflexion); the upper limit is the torque in the positive direction.
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

from torquelimits.package import anderson2007 as a7

G = 9.81
#: project joint -> (sign of the project angle relative to Anderson's, Anderson direction of
#: the project's positive torque, of its negative torque)
MAPPING = {"hip": (1, "flexion", "extension"), "knee": (1, "flexion", "extension"),
           "ankle": (-1, "extension", "flexion")}


@pytest.fixture(scope="module")
def table3(shared_dir):
    path = shared_dir / "reference" / "anderson2007_table3.csv"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    with open(path, newline="") as handle:
        return [row for row in csv.DictReader(handle) if row["age_group"] == "18-25"]


def test_shipped_coefficients_agree_with_the_reference_table(table3):
    shipped = a7.read_coefficients()
    assert len(shipped) == len(table3) == 12
    for row in table3:
        c = shipped[(row["joint"], row["direction"], row["sex"])]
        assert [c.c1, c.c2, c.c3, c.c4, c.c5, c.c6] == [float(row[f"C{k}"]) for k in range(1, 7)]


@pytest.mark.parametrize("joint", sorted(MAPPING))
def test_mapping_reproduces_published_peak_isometric_torques(table3, joint):
    sign, positive, negative = MAPPING[joint]
    for row in (r for r in table3 if r["joint"] == joint):
        published = float(row["peak_isometric_Nm_70kg_1.75m"])
        theta_peak = float(row["C3"])  # Anderson's angle of the isometric peak
        lower, upper = a7.hard_limits(f"{joint}_left", np.array([sign * theta_peak]), np.array([0.0]),
                                      70.0, 1.75, row["sex"])
        model = upper[0] if row["direction"] == positive else -lower[0]
        assert model == pytest.approx(published, rel=0.01), (joint, row["direction"], row["sex"])
        cohort_mass, cohort_height = float(row["cohort_mass_kg"]), float(row["cohort_height_m"])
        lower, upper = a7.hard_limits(joint, np.array([sign * theta_peak]), np.array([0.0]),
                                      cohort_mass, cohort_height, row["sex"])
        model = upper[0] if row["direction"] == positive else -lower[0]
        assert model == pytest.approx(float(row["peak_isometric_Nm_cohort_mean_body"]), rel=0.01)
        # A wrong angle sign moves the evaluation away from the peak where C3 is not ~0.
        if abs(theta_peak) > 0.3:
            wrong = a7.hard_limits(joint, np.array([-sign * theta_peak]), np.array([0.0]), 70.0, 1.75,
                                   row["sex"])
            wrong = wrong[1][0] if row["direction"] == positive else -wrong[0][0]
            assert wrong < 0.97 * published


@pytest.mark.parametrize("joint", sorted(MAPPING))
def test_velocity_sign_concentric_is_weaker_and_reaches_zero(table3, joint):
    sign, positive, negative = MAPPING[joint]
    angle = np.array([0.3])
    lower0, upper0 = a7.hard_limits(joint, angle, np.array([0.0]), 70.0, 1.75)
    # Moving in the positive direction is concentric for the positive (upper) torque and
    # eccentric for the negative one; concentric is weaker than isometric, and at equal speed
    # eccentric is stronger than concentric (the (1 - C6 w) factor, C6 > 0).
    lower_p, upper_p = a7.hard_limits(joint, angle, np.array([1.0]), 70.0, 1.75)
    lower_n, upper_n = a7.hard_limits(joint, angle, np.array([-1.0]), 70.0, 1.75)
    assert upper_p[0] < upper0[0] and -lower_n[0] < -lower0[0]
    assert upper_n[0] > upper_p[0] and -lower_p[0] > -lower_n[0]
    for row in (r for r in table3 if r["joint"] == joint and r["sex"] == "male"
                and r["omega_zero_conc_rad_s"]):
        w0 = float(row["omega_zero_conc_rad_s"])
        velocity = np.array([w0 if row["direction"] == positive else -w0])
        lower, upper = a7.hard_limits(joint, angle, velocity * 0.999, 70.0, 1.75)
        value = upper[0] if row["direction"] == positive else -lower[0]
        assert 0.0 <= value < 0.01 * float(row["peak_isometric_Nm_70kg_1.75m"])


def test_unknown_joints_and_bad_bodies_are_refused():
    assert a7.anatomical_joint("knee_left") == "knee" and a7.anatomical_joint("left_ankle") == "ankle"
    assert a7.anatomical_joint("elbow_left") is None
    with pytest.raises(a7.AndersonError, match="elbow"):
        a7.hard_limits("elbow", np.zeros(1), np.zeros(1), 70, 1.75)
    with pytest.raises(a7.AndersonError, match="positive"):
        a7.hard_limits("knee", np.zeros(1), np.zeros(1), -70, 1.75)
    with pytest.raises(a7.AndersonError, match="female"):
        a7.coefficients("knee", "flexion", "other")


def test_ankle_sign_follows_the_plantarflexor_stance_moment(table3):
    # Positive mean torque: the positive direction is plantarflexion (sign -1), else dorsiflexion.
    assert a7.hinge_sign("ankle_left", np.array([40.0, 60.0, -5.0])) == -1
    assert a7.hinge_sign("ankle_left", np.array([-40.0, -60.0, 5.0])) == 1
    assert a7.hinge_sign("knee_left", np.array([-40.0])) == 1 and a7.hinge_sign("elbow", np.zeros(1)) is None
    # With sign +1 the ankle's positive (upper) torque is dorsiflexion, peaking at +C3 of dorsiflexion.
    dorsi = next(r for r in table3 if r["joint"] == "ankle" and r["direction"] == "flexion" and r["sex"] == "male")
    plantar = next(r for r in table3 if r["joint"] == "ankle" and r["direction"] == "extension" and r["sex"] == "male")
    lower, upper = a7.hard_limits("ankle", np.array([float(dorsi["C3"]), float(plantar["C3"])]), np.zeros(2),
                                  70.0, 1.75, sign=1)
    assert upper[0] == pytest.approx(float(dorsi["peak_isometric_Nm_70kg_1.75m"]), rel=0.01)
    assert -lower[1] == pytest.approx(float(plantar["peak_isometric_Nm_70kg_1.75m"]), rel=0.01)
