"""Benchmark: covariance mode on a 5-day translunar case with tracking from three stations
every 10 minutes and a 4-parameter consider set (three range biases and the Moon's GM).

Prints the time of `mis` (the covariance mode of a .mis scenario, through the runner) and of a
straightforward numpy/scipy implementation of the same analysis written here (scipy DOP853
with a Python right-hand side reading each jplephem segment once per call, the gravity gradient
only with the STM, finite differences for the GM column, the partitioned equations with explicit
inverses), the ratios, and how far apart their final covariances are.

mis is timed twice after a warm-up run (numba's compiled kernels and the ephemeris loaded, as in
any run after the first): cold, with the station-geometry cache (frames.earth_fixed_and_rate's
memo of the Earth rotation at each measurement epoch) emptied, as a single run sees it; and
warm, a second run at the same epochs, as every Monte Carlo sample after the first sees it.

    python bench/covariance.py
"""

from __future__ import annotations

import math
import time
from importlib.resources import files

import numpy as np
from jplephem.spk import SPK
from scipy.integrate import solve_ivp

from mis.interpreter.output.recorder import QuietRecorder
from mis.interpreter.run.execute import run
from mis.interpreter.frontend.session import check_text
from mis.stdlib import frames
from mis.stdlib.frames import earth_fixed_and_rate, geodetic_to_ecef

STATIONS = {  # name: (lat, lon, alt) deg, deg, km
    "goldstone": (35.4267, -116.89, 1.0),
    "madrid": (40.4314, -4.2481, 0.8),
    "canberra": (-35.4014, 148.9817, 0.7),
}
MASK = math.radians(10.0)
SCENARIO = '''mission "bench" {{
  epoch 2026-03-01T00:00:00 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
  estimator kalman {{ square_root false }}
  mode covariance
}}
body Moon {{ gm_sigma 0.01 km^3/s^2 consider }}
spacecraft probe {{ mass 500 kg }}
{stations}
initial injection at T0 {{
  state cartesian ICRF Earth {{ r [6182.037261, -2068.183615, -880.406631] km; v [1.889645198, 9.446122846, 5.170167732] km/s }}
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}}
measure dsn from T0 + 1 h to T0 + 5 d every 10 min {{
{measurements}
}}
terminate at T0 + 5 d
'''
SIG_RANGE, SIG_RATE, SIG_BIAS, SIG_GM = 0.01, 1e-6, 0.005, 0.01


def scenario() -> str:
    st = "\n".join(f"station {n} {{ lat {a} deg; lon {o} deg; alt {h} km; min_elevation 10 deg }}"
                   for n, (a, o, h) in STATIONS.items())
    ms = "\n".join(f"  range {n} {{ sigma 10 m; bias 5 m consider }}\n  range_rate {n} {{ sigma 1 mm/s }}"
                   for n in STATIONS)
    return SCENARIO.format(stations=st, measurements=ms)


class _Capture(QuietRecorder):
    def __init__(self):
        self.last = None
        self.count = 0

    def measurement(self, *a): self.count += 1
    def covariance(self, v, rec): self.last = rec


def ours() -> tuple[float, np.ndarray, int]:
    s = check_text(scenario()).loaded.scenario
    t = time.perf_counter()
    cap = _Capture()
    result = run(s, "covariance", None, [cap])
    assert result.status == "ok", result.failure
    return time.perf_counter() - t, np.array(cap.last["P"]), cap.count


# ---- the straightforward implementation -----------------------------------------------------------

GM = {"Earth": 398600.436233, "Moon": 4902.800076, "Sun": 132712440040.944}


class Plain:
    def __init__(self):
        self.k = SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))

    def positions(self, et):
        """The Moon and the Sun relative to the Earth: each DE421 segment read once."""
        jd2 = et / 86400.0
        emb, earth = self.k[0, 3].compute(2451545.0, jd2), self.k[3, 399].compute(2451545.0, jd2)
        moon = self.k[3, 301].compute(2451545.0, jd2) - earth
        return moon, self.k[0, 10].compute(2451545.0, jd2) - emb - earth

    def rhs(self, t, y, gm_moon):
        r = y[:3]
        stm = y.size > 6
        a = -GM["Earth"] * r / np.linalg.norm(r) ** 3
        if stm:
            n = np.linalg.norm(r)
            g = -GM["Earth"] * (np.eye(3) / n**3 - 3 * np.outer(r, r) / n**5)
        for rb, mu in zip(self.positions(t), (gm_moon, GM["Sun"]), strict=True):
            d = rb - r
            nd = np.linalg.norm(d)
            a = a + mu * (d / nd**3 - rb / np.linalg.norm(rb) ** 3)
            if stm:
                g = g - mu * (np.eye(3) / nd**3 - 3 * np.outer(d, d) / nd**5)
        out = np.empty_like(y)
        out[:3], out[3:6] = y[3:6], a
        if stm:
            phi = y[6:].reshape(6, 6)
            amat = np.zeros((6, 6))
            amat[:3, 3:], amat[3:, :3] = np.eye(3), g
            out[6:] = (amat @ phi).ravel()
        return out

    def step(self, t0, x0, t1, gm_moon, stm):
        y0 = np.concatenate([x0, np.eye(6).ravel()]) if stm else x0
        sol = solve_ivp(self.rhs, (t0, t1), y0, method="DOP853", rtol=1e-12, atol=1e-12, args=(gm_moon,))
        return sol.y[:, -1]

    def run(self, t0, x0, p0, epochs):
        n = 10  # x (6), 3 biases, GM Moon: all consider
        p = np.zeros((n, n))
        p[:6, :6] = p0
        for i in range(6, 9):
            p[i, i] = SIG_BIAS**2
        p[9, 9] = SIG_GM**2
        t, x = t0, x0.copy()
        sites = {name: geodetic_to_ecef(math.radians(a), math.radians(o), h) for name, (a, o, h) in STATIONS.items()}
        count = 0
        for et in epochs:
            y = self.step(t, x, et, GM["Moon"], True)
            phi = y[6:].reshape(6, 6)
            dg = 1e-7 * GM["Moon"]
            theta = (self.step(t, x, et, GM["Moon"] + dg, False)[:6] - self.step(t, x, et, GM["Moon"] - dg, False)[:6]) / (2 * dg)
            big = np.eye(n)
            big[:6, :6], big[:6, 9] = phi, theta
            p = big @ p @ big.T
            x, t = y[:6], et
            rmat, rdot = earth_fixed_and_rate(et)
            for j, (name, site) in enumerate(sites.items()):
                rs, vs = rmat.T @ site, rdot.T @ site
                rho = x[:3] - rs
                up = rs / np.linalg.norm(rs)
                if math.asin(rho @ up / np.linalg.norm(rho)) < MASK:
                    continue
                rng = np.linalg.norm(rho)
                drho = x[3:] - vs
                rate = rho @ drho / rng
                for kind in ("range", "rate"):
                    h = np.zeros((1, n))
                    if kind == "range":
                        h[0, :3], h[0, 6 + j], r = rho / rng, 1.0, SIG_RANGE**2
                    else:
                        h[0, :3], h[0, 3:6], r = drho / rng - rho * rate / rng**2, rho / rng, SIG_RATE**2
                    jm = h @ p @ h.T + r
                    k = p @ h.T @ np.linalg.inv(jm)
                    k[6:] = 0.0  # consider rows
                    imk = np.eye(n) - k @ h
                    p = imk @ p @ imk.T + k * r @ k.T
                    count += 1
        return p, count


def plain() -> tuple[float, np.ndarray, int]:
    s = check_text(scenario()).loaded.scenario
    t0 = s.mission.epoch.et
    x0 = np.array([*s.events[0].state.r, *s.events[0].state.v])
    p0 = np.array(s.events[0].covariance.matrix())
    epochs = [t0 + 3600.0 + 600.0 * k for k in range(int((5 * 86400 - 3600) / 600) + 1)]
    impl = Plain()
    t = time.perf_counter()
    p, count = impl.run(t0, x0, p0, epochs)
    return time.perf_counter() - t, p[:6, :6], count


def main() -> None:
    ours()  # warm-up: numba's compiled kernels and the ephemeris are not what this measures
    frames._earth_fixed_cached.cache_clear()
    t_cold, p_ours, n_ours = ours()
    t_warm, p_warm, _ = ours()
    assert np.array_equal(p_ours, p_warm)
    t_plain, p_plain, n_plain = plain()
    scale = np.sqrt(np.outer(np.diag(p_plain), np.diag(p_plain)))
    diff = np.max(np.abs(p_ours - p_plain) / scale)
    print("5-day translunar covariance, 3 stations every 10 min, 4 consider parameters")
    print(f"  measurements processed   mis {n_ours}   plain {n_plain}")
    print(f"  plain numpy/scipy        {t_plain:8.3f} s")
    print(f"  mis covariance mode      {t_cold:8.3f} s cold station-geometry cache (a single run)")
    print(f"                           {t_warm:8.3f} s warm (a second run at the same epochs)")
    print(f"  ratio (plain / mis)      {t_plain / t_cold:8.1f} x cold, {t_plain / t_warm:.1f} x warm")
    print(f"  final covariance, largest difference relative to sqrt(Pii Pjj): {diff:.2e}")


if __name__ == "__main__":
    main()
