"""Orbit evolution speed: the `averaged` propagator against full integration (`nbody`) of the
same forces, measured in the same run (issue 15, item 6).

    python bench/averaging.py [--days 365] [--repeats 3]

The case is scenarios/raeb/raeb_evolution.mis: RAE-B's post-trim 2838 km circular lunar orbit
(116.5 deg), the GRAIL GL0660B field to degree and order 8 in the Moon's principal-axis frame,
the Earth and the Sun, over --days. Full integration is `nbody` (compiled DOP853, rtol = atol =
1e-12, the plugin default); averaging is `averaged` with the scenario's quadrature (6 x 6 points,
forces fixed over the averaging revolution) and MAESTRO's 3 x 6, both at mean_rtol 1e-9. Each
time includes the averaging's start-up (one osculating revolution); the numba kernels are
compiled (or loaded from the cache) before timing. Times are the best of --repeats (the machine
may be shared), CPU time of this process.

It prints each time, the speed-up (full / averaged), and the largest difference over the span
between the averaged mean eccentricity and inclination and the one-revolution running means of
the full integration's osculating ones (sampled every 10 days), so that the speed is compared
together with the accuracy it buys.
"""

from __future__ import annotations

import argparse
import math
import time
from types import SimpleNamespace

import numpy as np

from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.propagators.averaged import AveragedPropagator, elements

ET = -837564918.631895  # 1973-06-17T11:03:57.184 UTC
X0 = np.array([-2120.2426783150, -1473.2853552342, 1178.1831072233,
               -0.87307630541602, 0.73579473750642, -0.65108558104348])


def params(intervals: int, points: int) -> SimpleNamespace:
    return SimpleNamespace(center="Moon", bodies=("Moon", "Earth", "Sun"), zonal=(), harmonics=("Moon",),
                           srp=False, srp_area=1e-6, srp_cr=1.3, srp_mass=1000.0, rtol=1e-12, atol=1e-12,
                           max_step=86400.0, max_steps=1_000_000, wall_time=600.0, intervals=intervals,
                           points=points, mean_rtol=1e-9, time_window="fixed")


def best(fn, repeats: int) -> tuple[float, object]:
    out, times = None, []
    for _ in range(repeats):
        t = time.process_time()
        out = fn()
        times.append(time.process_time() - t)
    return min(times), out


def ecc_incl(el: np.ndarray) -> tuple[float, float]:
    return math.hypot(el[1], el[2]), math.degrees(el[3])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=365.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    env = Environment(Ephemeris("de421"))
    t1 = ET + args.days * 86400.0
    props = {"6 x 6": AveragedPropagator(params(6, 6), env), "3 x 6 (MAESTRO)": AveragedPropagator(params(3, 6), env)}
    full_prop = next(iter(props.values())).full
    for p in props.values():  # compile or load the kernels
        p.propagate(ET, X0, ET + 86400.0)
    mu = full_prop.mu_c
    tau = 2 * math.pi * math.sqrt(elements(X0, mu)[0] ** 3 / mu)
    t_full, full = best(lambda: full_prop.propagate(ET, X0, t1 + tau), args.repeats)
    print(f"RAE-B lunar orbit, GL0660B 8 x 8 + Earth + Sun, {args.days:g} days")
    print(f"  full integration (nbody, DOP853 1e-12): {t_full:8.3f} s CPU, {full.steps} steps")
    checks = ET + 86400.0 * np.arange(10.0, args.days + 1e-9, 10.0)
    for name, p in props.items():
        t_avg, arc = best(lambda p=p: p.propagate(ET, X0, t1), args.repeats)
        de = di = 0.0
        for tc in checks:
            ts = tc + np.linspace(-0.5 * tau, 0.5 * tau, 201)
            osc = np.array([elements(full.state(t), mu) for t in ts])
            running = np.trapezoid(osc, ts, axis=0) / tau
            (e_m, i_m), (e_r, i_r) = ecc_incl(arc.mean_elements(tc)), ecc_incl(running)
            de, di = max(de, abs(e_m - e_r)), max(di, abs(i_m - i_r))
        print(f"  averaged {name:16s}: {t_avg:8.3f} s CPU, speed-up {t_full / t_avg:5.1f}x; "
              f"largest |mean - running mean|: e {de:.1e}, i {di:.1e} deg")


if __name__ == "__main__":
    main()
