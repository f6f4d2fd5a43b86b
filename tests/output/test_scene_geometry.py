"""The geometry behind the Foxglove scene and the plots: quaternions against rotation matrices,
and the drawn path between state records against the Kepler orbit it samples."""

from __future__ import annotations

import numpy as np
import pytest

from mis.interpreter.output import paths
from mis.interpreter.output.foxglove import quaternion_of_matrix, quaternion_x_to
from mis.stdlib.kepler import kepler_step


def rotation(q: dict) -> np.ndarray:
    """The rotation matrix of a unit quaternion (x, y, z, w), the textbook formula."""
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("d", [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, -3], [1e-9, -1, 0], [-1, 1e-13, 0],
                               [0.3, -2.0, 5.0]])
def test_quaternion_x_to_turns_x_onto_the_direction(d):
    d = np.array(d, dtype=float)
    m = rotation(quaternion_x_to(d))
    assert m @ [1, 0, 0] == pytest.approx(d / np.linalg.norm(d), abs=1e-12)
    assert m.T @ m == pytest.approx(np.eye(3), abs=1e-12)


def test_quaternion_of_matrix_inverts_the_rotation_matrix():
    rng = np.random.default_rng(11)
    mats = [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1]), np.eye(3)]  # half turns
    for _ in range(200):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        mats.append(q if np.linalg.det(q) > 0 else -q)
    for m in mats:
        assert rotation(quaternion_of_matrix(m)) == pytest.approx(m, abs=1e-12)


def test_dense_path_follows_the_kepler_orbit_between_records():
    """A low orbit sampled every 10 min (a tenth of a revolution): the Hermite path stays within a
    few km of the true orbit, where chords between the records cut hundreds of km inside it."""
    mu, r0, v0 = 398600.436233, np.array([6778.0, 0, 0]), np.array([0, 7.0, 3.0])
    step = 600.0
    et = np.arange(0, 6 * 3600.0 + 1, step)
    samples = [kepler_step(mu, r0, v0, t) for t in et]
    r = np.array([s[0] for s in samples])
    v = np.array([s[1] for s in samples])
    t_dense, r_dense = paths.dense(et, r, v)
    assert len(t_dense) > 8 * len(et) and np.all(np.diff(t_dense) > 0)
    truth = np.array([kepler_step(mu, r0, v0, t)[0] for t in t_dense])
    hermite = np.max(np.linalg.norm(r_dense - truth, axis=1))
    chords = np.max(np.linalg.norm(paths.at(et, r, t_dense) - truth, axis=1))
    assert hermite < 6.0 and chords > 100.0
    assert r_dense[np.searchsorted(t_dense, et)] == pytest.approx(r)  # through every record


def test_thinned_cruise_keeps_its_shape_with_few_records():
    """A heliocentric cruise recorded every 10 min: a few records a day draw it to within 1 km."""
    mu, r0, v0 = 132712440040.944, np.array([1.496e8, 0, 0]), np.array([0, 32.0, 1.0])
    et = np.arange(0, 60 * 86400.0 + 1, 600.0)
    samples = [kepler_step(mu, r0, v0, t) for t in et]
    r = np.array([s[0] for s in samples])
    v = np.array([s[1] for s in samples])
    keep = paths.thin(et, r, v=v)
    assert keep[0] == 0 and keep[-1] == len(et) - 1 and len(keep) < len(et) / 20
    t_dense, r_dense = paths.dense(et[keep], r[keep], v[keep])
    truth = np.array([kepler_step(mu, r0, v0, t)[0] for t in t_dense[::7]])
    assert np.max(np.linalg.norm(r_dense[::7] - truth, axis=1)) < 1.0


def test_thinning_keeps_both_records_of_a_maneuver():
    et = np.array([0.0, 600, 1200, 1200, 1800, 2400])
    r = np.array([[1.5e8, k * 1e4, 0] for k in range(6)], dtype=float)
    r[3] = r[2]
    v = np.tile([0.0, 30.0, 0.0], (6, 1))
    v[3:, 2] = 0.5
    assert list(paths.thin(et, r, v=v)) == [0, 2, 3, 5]


def test_a_maneuver_is_a_break_not_an_interval():
    et = np.array([0.0, 60.0, 60.0, 120.0])
    r = np.array([[7000.0, 0, 0], [7000.0, 450, 0], [7000.0, 450, 0], [6990.0, 900, 0]])
    v = np.array([[0, 7.5, 0], [-0.1, 7.5, 0], [-0.1, 7.6, 0.1], [-0.3, 7.6, 0.1]])
    t_dense, r_dense = paths.dense(et, r, v)
    assert np.all(np.diff(t_dense) > 0)  # the repeated epoch is not an interval of zero length
    assert r_dense[-1] == pytest.approx(r[-1])


def test_dense_path_breaks_at_a_maneuver_and_cuts_each_interval_by_its_turn():
    """Two records at one epoch (a maneuver) are a break: no piece between them; an interval whose
    direction turns by 9 deg is cut into 5 pieces
    (MAX_TURN_DEG = 2); an interval from a zero radius is one piece."""
    deg = np.radians
    r = np.array([[7000.0, 0, 0], [7000 * np.cos(deg(9)), 7000 * np.sin(deg(9)), 0],
                  [7000 * np.cos(deg(9)), 7000 * np.sin(deg(9)), 0], [0.0, 0, 0], [0.0, 7000, 0]])
    v = np.array([[0.0, 7.5, 0], [-1.3, 7.4, 0], [-1.4, 7.6, 0], [0.0, 7.5, 0], [-7.5, 0, 0]])
    et = np.array([0.0, 93.0, 93.0, 200.0, 300.0])
    t, p = paths.dense(et, r, v)
    assert list(t) == pytest.approx([0, 93 / 5, 2 * 93 / 5, 3 * 93 / 5, 4 * 93 / 5, 93, 200, 300])
    assert p[5] == pytest.approx(r[1]) and p[6] == pytest.approx(r[3]) and p[7] == pytest.approx(r[4])
    assert paths.dense(et[:1], r[:1], v[:1])[1].shape == (1, 3)


def test_ephemeris_positions_at_many_epochs_are_jplephem_s():
    """Ephemeris.positions (the recorder's batch of body positions) against jplephem's own
    evaluation of DE421, Moon and Sun about the Earth at 300 epochs."""
    from importlib.resources import files

    from jplephem.spk import SPK

    from mis.stdlib.ephemeris import Ephemeris

    et = 825568136.0 + np.linspace(-3e6, 3e6, 300)
    kernel = SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))
    jd = (2451545.0, et / 86400.0)  # two-part Julian dates, as jplephem takes them for full precision
    earth = kernel[3, 399].compute(*jd) + kernel[0, 3].compute(*jd)
    moon = kernel[3, 301].compute(*jd) - kernel[3, 399].compute(*jd)
    sun = kernel[0, 10].compute(*jd) - earth
    kernel.close()
    eph = Ephemeris()
    assert np.max(np.abs(eph.positions("Moon", "Earth", et) - moon.T)) < 1e-6
    assert np.max(np.abs(eph.positions("Sun", "Earth", et) - sun.T)) < 1e-4
    assert eph.positions("Earth", "Earth", et).shape == (300, 3)
    with pytest.raises(ValueError):
        eph.positions("Moon", "Earth", [1e12])
