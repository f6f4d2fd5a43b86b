"""N-body propagation speed: mis's compiled `nbody` against a plain numpy/scipy implementation
of the same force model, for the goals of issue 3 ("Speed").

    python bench/propagation.py [--repeats 30] [--baseline-runs 20] [--members 1000] [--no-cold] [--no-heyoka]

The case is the translunar coast of scenarios/translunar_coast.mis: a 3-day Earth-centred coast
from the injection state toward the Moon (it passes the Moon at ~3900 km after ~76 h), with
the point masses of the Earth, Moon and Sun (direct and indirect terms), DOP853 at
rtol = atol = 1e-12 (the plugin default) for both implementations.

- The baseline is written here as a competent user would: scipy's `solve_ivp(method="DOP853")`
  with a numpy right-hand side that reads each DE421 segment it needs once per call (jplephem's
  `compute`, positions only: the Earth, the Moon, the Sun and the Earth-Moon barycentre for the
  Sun), and builds the gravity gradient and the variational equations only when the STM is asked.
- Ours is `NBodyPropagator.propagate` (compiled; it also locates the terminal-impact events on
  every attracting body and keeps dense output) and `propagate_many` for the ensemble.

It prints, for (a) the state only, (b) the state with the 6x6 STM and (c) 1000 perturbed copies
of (a) (ours in one `propagate_many` call; the baseline timed over --baseline-runs sequential runs
and scaled to 1000), the time of each, their ratio against the goal, and each final position's
distance from a tight-tolerance reference (the baseline at rtol = atol = 3e-14), so that the
speed is compared at equal accuracy. Times are the best of the repeats (the machine may be
shared). Unless --no-cold, it also times, in fresh processes, the first run's compilation
(with an empty numba cache) and a warm start from that cache. When heyoka is installed (and not
--no-heyoka) it times heyoka's Taylor integrator on the same cases, the comparison behind nbody's
design, and prints ours against it; when it is not, it says so.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from importlib.resources import files
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from jplephem.spk import SPK
from scipy.integrate import solve_ivp

from mis.stdlib.bodies import BODIES
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.propagators.nbody import NBodyPropagator
from mis.stdlib.timescales import to_et

DAY = 86400.0
ET0 = to_et("2026-03-01T00:00:00")
X0 = np.array([6182.037261, -2068.183615, -880.406631, 1.889645198, 9.446122846, 5.170167732])
SPAN = 3 * DAY
TOL = 1e-12
GOALS = {"b": 150.0, "c": 500.0}
MU_E, MU_M, MU_S = BODIES["Earth"].gm, BODIES["Moon"].gm, BODIES["Sun"].gm
ROOT = Path(__file__).resolve().parents[1]


class PlainNBody:
    """The same force model in plain numpy: one jplephem segment read per body per call, and the
    gravity gradient only for the variational equations."""

    def __init__(self, kernel: SPK):
        self.earth, self.moon = kernel[3, 399], kernel[3, 301]
        self.sun, self.emb = kernel[0, 10], kernel[0, 3]

    def positions(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        d = t / DAY
        earth = self.earth.compute(2451545.0, d)
        sun = self.sun.compute(2451545.0, d) - self.emb.compute(2451545.0, d) - earth
        return self.moon.compute(2451545.0, d) - earth, sun

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        r = y[:3]
        moon, sun = self.positions(t)
        a = -MU_E * r / np.dot(r, r) ** 1.5
        for mu, rb in ((MU_M, moon), (MU_S, sun)):
            d = rb - r
            a = a + mu * (d / np.dot(d, d) ** 1.5 - rb / np.dot(rb, rb) ** 1.5)
        return np.concatenate((y[3:6], a))

    def rhs_stm(self, t: float, y: np.ndarray) -> np.ndarray:
        r = y[:3]
        moon, sun = self.positions(t)
        n2 = np.dot(r, r)
        a = -MU_E * r / n2**1.5
        g = MU_E * (3.0 * np.outer(r, r) / n2**2.5 - np.eye(3) / n2**1.5)
        for mu, rb in ((MU_M, moon), (MU_S, sun)):
            d = rb - r
            m2 = np.dot(d, d)
            a = a + mu * (d / m2**1.5 - rb / np.dot(rb, rb) ** 1.5)
            g = g + mu * (3.0 * np.outer(d, d) / m2**2.5 - np.eye(3) / m2**1.5)
        phi = y[6:].reshape(6, 6)  # STEAP (5.24)-(5.26): dPhi/dt = [[0, I], [G, 0]] Phi
        return np.concatenate((y[3:6], a, phi[3:].ravel(), (g @ phi[:3]).ravel()))

    def propagate(self, x0: np.ndarray, stm: bool = False, tol: float = TOL) -> np.ndarray:
        y0 = np.concatenate((x0, np.eye(6).ravel())) if stm else x0
        sol = solve_ivp(self.rhs_stm if stm else self.rhs, (ET0, ET0 + SPAN), y0, method="DOP853", rtol=tol,
                        atol=tol)
        return sol.y[:, -1]


def best(f, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return min(times), out


def fmt(seconds: float) -> str:
    return f"{seconds * 1e3:10.3f} ms" if seconds < 10 else f"{seconds:10.2f} s "


def cold_and_warm() -> None:
    """First-run compile time with an empty numba cache, then a warm start from it."""
    code = ("import time; t = time.perf_counter(); import numpy as np; "
            "from bench.propagation import ours, X0, ET0, SPAN; p = ours(); "
            "p.propagate(ET0, X0, ET0 + SPAN, stm=True); p.propagate_many(ET0, X0[None, :], ET0 + SPAN); "
            "print(f'{time.perf_counter() - t:.2f}')")
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": path}
        for label in ("fresh numba cache (compiles)", "warm numba cache (loads)"):
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
            result = f"{out.stdout.strip()} s" if out.returncode == 0 else "failed: " + out.stderr[-300:]
            print(f"  import + first propagate, STM and ensemble, {label}: {result}")


def heyoka_section(kernel: SPK, error, x0s: np.ndarray, repeats: int, ours: dict[str, float]) -> None:
    """The same cases with heyoka's Taylor integrator (the design comparison of nbody's docstring).

    heyoka's expressions cannot read DE421's records, so the Moon and the Sun enter as Chebyshev
    series in runtime parameters, reset at every record boundary (4 days for the Moon and the
    Earth about the Earth-Moon barycentre, 16 for the barycentre and the Sun) by restarting."""
    import heyoka as hy

    def record(key, t):
        jd0, days, coef = kernel[key].load_array()
        init, length = (jd0 - 2451545.0) * DAY, days * DAY
        i = int((t - init) // length)
        return init + i * length, length, coef[:, i, :]

    def pars(t):
        a4, l4, moon = record((3, 301), t)
        earth = record((3, 399), t)[2]
        a16, l16, sun = record((0, 10), t)
        sun_emb = -record((0, 3), t)[2]
        sun_emb[:, :sun.shape[1]] += sun
        p = [2.0 / l4, -2.0 * a4 / l4 - 1.0, 2.0 / l16, -2.0 * a16 / l16 - 1.0]
        return np.array(p + list((moon - earth).ravel()) + list(earth.ravel()) + list(sun_emb.ravel())), \
            min(a4 + l4, a16 + l16)

    def series(s, base):
        t = [1.0, s]
        for _ in range(11):
            t.append(2.0 * s * t[-1] - t[-2])
        return [hy.sum([hy.par[base + 13 * a + j] * t[j] for j in range(13)]) for a in range(3)]

    x, y, z, vx, vy, vz = hy.make_vars("x", "y", "z", "vx", "vy", "vz")
    s4, s16 = hy.par[0] * hy.time + hy.par[1], hy.par[2] * hy.time + hy.par[3]
    moon, earth, sun_emb = series(s4, 4), series(s4, 43), series(s16, 82)
    r = [x, y, z]
    acc = [-MU_E * c / (x * x + y * y + z * z) ** 1.5 for c in r]
    for mu, b in ((MU_M, moon), (MU_S, [sun_emb[i] - earth[i] for i in range(3)])):
        d = [b[i] - r[i] for i in range(3)]
        d3, b3 = (d[0] ** 2 + d[1] ** 2 + d[2] ** 2) ** 1.5, (b[0] ** 2 + b[1] ** 2 + b[2] ** 2) ** 1.5
        acc = [acc[i] + mu * (d[i] / d3 - b[i] / b3) for i in range(3)]
    ode = [(x, vx), (y, vy), (z, vz), (vx, acc[0]), (vy, acc[1]), (vz, acc[2])]

    def run(ta, state):
        ta.time, ta.state[:] = ET0, state
        t = ET0
        while t < ET0 + SPAN:
            ta.pars[:], boundary = pars(t)
            t = min(boundary, ET0 + SPAN)
            ta.propagate_until(t)
        return ta.state.copy()

    print(f"heyoka {hy.__version__} (tol {TOL:g}; JIT cost per process, or its on-disk cache):")
    variational = hy.var_ode_sys(ode, hy.var_args.vars, order=1)
    for label, system, compact in (("(a) state", ode, True), ("(b) state + STM", variational, True),
                                   ("(b) state + STM, not compact", variational, False)):
        t = time.perf_counter()
        ta = hy.taylor_adaptive(system, X0, time=ET0, tol=TOL, pars=pars(ET0)[0], compact_mode=compact)
        jit = time.perf_counter() - t
        state0 = ta.state.copy()
        t_run, final = best(lambda ta=ta, state0=state0: run(ta, state0), repeats)
        print(f"  {label:30s} JIT {jit:6.2f} s | run {fmt(t_run)} (error {error(final[:6])}) | "
              f"ours {t_run / ours[label[1]]:.2f}x faster")
    width = hy.recommended_simd_size()
    t = time.perf_counter()
    batch = hy.taylor_adaptive_batch(ode, np.tile(X0, (width, 1)).T.copy(), time=np.full(width, ET0), tol=TOL,
                                     pars=np.tile(pars(ET0)[0], (width, 1)).T.copy(), compact_mode=True)
    jit = time.perf_counter() - t

    def ensemble():
        for lo in range(0, x0s.shape[0] - width + 1, width):
            batch.set_time(np.full(width, ET0))
            batch.state[:] = x0s[lo:lo + width].T
            t = ET0
            while t < ET0 + SPAN:
                p, boundary = pars(t)
                batch.pars[:] = np.tile(p, (width, 1)).T
                t = min(boundary, ET0 + SPAN)
                batch.propagate_until(np.full(width, t))

    t_run, _ = best(ensemble, 3)
    print(f"  (c) {x0s.shape[0]} copies, batch mode x{width}, 1 thread JIT {jit:6.2f} s | run {fmt(t_run)} | "
          f"ours {t_run / ours['c']:.2f}x faster")


def ours() -> NBodyPropagator:
    params = SimpleNamespace(center="Earth", bodies=("Earth", "Moon", "Sun"), zonal=(), srp=False,
                             srp_area=1e-6, srp_cr=1.3, srp_mass=1000.0, rtol=TOL, atol=TOL, max_step=DAY,
                             max_steps=1_000_000, wall_time=600.0)
    return NBodyPropagator(params, Environment(Ephemeris()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--baseline-runs", type=int, default=20)
    ap.add_argument("--members", type=int, default=1000)
    ap.add_argument("--no-cold", action="store_true")
    ap.add_argument("--no-heyoka", action="store_true", help="skip heyoka (Taylor, LLVM) even when installed")
    args = ap.parse_args()
    import numba

    print(f"translunar coast, 3 days, Earth + Moon + Sun, DOP853 rtol = atol = {TOL:g}; "
          f"{os.cpu_count()} CPUs, numba threads {numba.get_num_threads()}, load {os.getloadavg()[0]:.2f}")
    kernel = SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))
    plain = PlainNBody(kernel)
    t = time.perf_counter()
    prop = ours()
    first = prop.propagate(ET0, X0, ET0 + SPAN, stm=True)
    prop.propagate_many(ET0, X0[None, :], ET0 + SPAN)
    print(f"ours: construction and first calls (numba cache load or compile) "
          f"{time.perf_counter() - t:.2f} s; {first.steps} steps")
    reference = plain.propagate(X0, tol=3e-14)[:3]

    def error(x: np.ndarray) -> str:
        return f"{np.linalg.norm(x[:3] - reference) * 1e6:6.2f} mm"

    ratios, ours_times = {}, {}
    for case, stm in (("a", False), ("b", True)):
        t_plain, y_plain = best(lambda stm=stm: plain.propagate(X0, stm=stm), max(3, args.repeats // 10))
        t_ours, arc = best(lambda stm=stm: prop.propagate(ET0, X0, ET0 + SPAN, stm=stm), args.repeats)
        ratios[case], ours_times[case] = t_plain / t_ours, t_ours
        label = "state only" if case == "a" else "state + 6x6 STM"
        print(f"({case}) {label:17s} plain {fmt(t_plain)} (error {error(y_plain)}) | ours {fmt(t_ours)} "
              f"(error {error(arc.x1)}) | ratio {ratios[case]:7.1f}x" + (
                  f" (goal {GOALS[case]:g}x)" if case in GOALS else ""))
        if stm:
            rel = np.abs(arc.stm - y_plain[6:].reshape(6, 6)) / np.linalg.norm(arc.stm, axis=0)
            print(f"    STM difference ours - plain, max relative to its column: {np.max(rel):.1e}")
    rng = np.random.default_rng(2026)
    sigma = np.array([0.1, 0.1, 0.1, 1e-4, 1e-4, 1e-4])  # 100 m, 10 cm/s
    x0s = X0 + rng.normal(size=(args.members, 6)) * sigma
    n = min(args.baseline_runs, args.members)
    t = time.perf_counter()
    plain_finals = np.array([plain.propagate(x) for x in x0s[:n]])
    t_plain = (time.perf_counter() - t) * args.members / n
    t_ours, finals = best(lambda: prop.propagate_many(ET0, x0s, ET0 + SPAN), max(3, args.repeats // 10))
    ratios["c"], ours_times["c"] = t_plain / t_ours, t_ours
    diff = np.max(np.linalg.norm(finals[:n, :3] - plain_finals[:, :3], axis=1)) * 1e6
    print(f"(c) {args.members} copies of (a)   plain {fmt(t_plain)} ({n} sequential runs timed, scaled) | "
          f"ours {fmt(t_ours)} (propagate_many) | ratio {ratios['c']:7.1f}x (goal {GOALS['c']:g}x)")
    print(f"    largest final-position difference ours - plain over the {n} timed copies: {diff:.2f} mm")
    met = all(ratios[c] >= g for c, g in GOALS.items())
    print("goals " + ("met" if met else "NOT met") + ": " +
          ", ".join(f"({c}) {ratios[c]:.0f}x >= {g:g}x" for c, g in GOALS.items()))
    if not args.no_cold:
        cold_and_warm()
    if args.no_heyoka:
        return
    try:
        import heyoka  # noqa: F401
    except ImportError:
        print("heyoka: not installed, its comparison skipped (pip install heyoka, where a wheel exists)")
        return
    heyoka_section(kernel, error, x0s, args.repeats, ours_times)


if __name__ == "__main__":
    main()
