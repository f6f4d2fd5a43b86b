"""The coast of scenarios/translunar_coast.mis written as a plain scipy + jplephem script: the
independent whole-process baseline of bench/startup.py. It imports nothing of mis.

From the injection state (2026-02-28T16:27:47.799 UTC = ET 825568136.9843724 s), Earth-centred,
with the point masses of the Earth, Moon and Sun from DE421 (direct and indirect terms), DOP853 at
rtol = atol = 1e-11 as the scenario asks, it locates the Moon's sphere-of-influence entry (where
it prints the B-plane about the Moon, ecliptic pole) and stops at closest approach to the Moon.
Written as a competent user would: one ephemeris segment read per body per right-hand side
(positions only; velocities only in the event that needs them), no variational equations.

    python bench/plain_coast.py   # prints one JSON line
"""

import json
from importlib.resources import files

import numpy as np
from jplephem.spk import SPK
from scipy.integrate import solve_ivp

GM_EARTH, GM_MOON, GM_SUN = 398600.436233, 4902.800076, 132712440040.944  # km^3/s^2 (DE421)
R_SOI_MOON = 384400.0 * (GM_MOON / GM_EARTH) ** 0.4  # Laplace sphere of influence, km
ET0 = 825568136.9843724
X0 = np.array([6575.751741, 95.812467, -149.113609, -0.2579063372, 9.5985733866, -5.2058632211])
J2000, DAY = 2451545.0, 86400.0
OBLIQUITY = np.radians(23.43929111)
ECLIPTIC_POLE = np.array([0.0, -np.sin(OBLIQUITY), np.cos(OBLIQUITY)])

kernel = SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))
EARTH, MOON, SUN, EMB = kernel[3, 399], kernel[3, 301], kernel[0, 10], kernel[0, 3]


def moon_and_sun(t):
    """Moon and Sun positions relative to the Earth at ET t (km)."""
    d = t / DAY
    earth = EARTH.compute(J2000, d)
    return MOON.compute(J2000, d) - earth, SUN.compute(J2000, d) - EMB.compute(J2000, d) - earth


def rhs(t, y):
    r = y[:3]
    moon, sun = moon_and_sun(t)
    a = -GM_EARTH * r / np.dot(r, r) ** 1.5
    for gm, rb in ((GM_MOON, moon), (GM_SUN, sun)):
        d = rb - r
        a = a + gm * (d / np.dot(d, d) ** 1.5 - rb / np.dot(rb, rb) ** 1.5)
    return np.concatenate((y[3:], a))


def about_moon(t, y):
    d = t / DAY
    pm, vm = MOON.compute_and_differentiate(J2000, d)
    pe, ve = EARTH.compute_and_differentiate(J2000, d)
    return y[:3] - (pm - pe), y[3:] - (vm - ve) / DAY


def soi_entry(t, y):
    d = t / DAY
    return np.linalg.norm(y[:3] - (MOON.compute(J2000, d) - EARTH.compute(J2000, d))) - R_SOI_MOON


def closest_approach(t, y):
    r, v = about_moon(t, y)
    return np.dot(r, v)


soi_entry.direction = -1
closest_approach.direction, closest_approach.terminal = 1, True


def b_plane(r, v, mu, pole):
    """B.T, B.R (km) of the hyperbola through (r, v) about a body of GM mu."""
    h = np.cross(r, v)
    e_vec = ((v @ v - mu / np.linalg.norm(r)) * r - (r @ v) * v) / mu
    e = np.linalg.norm(e_vec)
    h_hat, e_hat = h / np.linalg.norm(h), e_vec / e
    s = e_hat / e + np.sqrt(1.0 - 1.0 / e**2) * np.cross(h_hat, e_hat)  # incoming asymptote
    b = (np.linalg.norm(h) ** 2 / mu) / np.sqrt(e**2 - 1.0) * np.cross(s, h_hat)
    t_hat = np.cross(s, pole) / np.linalg.norm(np.cross(s, pole))
    return b @ t_hat, b @ np.cross(s, t_hat)


def main():
    sol = solve_ivp(rhs, (ET0, ET0 + 10 * DAY), X0, method="DOP853", rtol=1e-11, atol=1e-11,
                    events=(soi_entry, closest_approach))
    t_soi, y_soi = sol.t_events[0][0], sol.y_events[0][0]
    bdt, bdr = b_plane(*about_moon(t_soi, y_soi), GM_MOON, ECLIPTIC_POLE)
    t_ca, y_ca = sol.t_events[1][0], sol.y_events[1][0]
    print(json.dumps({"soi_entry_et": t_soi, "bdt_km": bdt, "bdr_km": bdr, "arrival_et": t_ca,
                      "rp_km": float(np.linalg.norm(about_moon(t_ca, y_ca)[0])), "rhs_calls": sol.nfev}))


if __name__ == "__main__":
    main()
