"""Resource guards (interpreter/frontend/guards.py): `mis check` predicts a run's measurements, samples,
state records, burn times and pulses from the scenario's numbers and refuses, at the number,
a run over the stated limits (the audit's cases of issue 20 passed `mis check` and ended in
MemoryError or never ended). The truth: the counts computed here by hand from the window
arithmetic, the rocket equation (MAESTRO 3.1.1) and STEAP (4.60)-(4.61); the limits are exact
(one measurement over is refused, the count at the limit passes)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from mis.interpreter import cli
from mis.interpreter.frontend import guards
from mis.interpreter.frontend.session import check_text

MIS = Path(sys.executable).parent / "mis"


def scenario(extra: str = "", engine: str = "", terminate: str = "T0 + 1 d") -> str:
    return f"""mission "guards" {{ epoch 2026-01-01T00:00:00 UTC }}
spacecraft probe {{ mass 500 kg{engine} }}
station gs {{ lat 10 deg }}
initial injection at T0 {{
  state keplerian ICRF Earth {{ a 7000 km; e 0.001; i 10 deg }}
}}
{extra}
terminate at {terminate}
"""


def limits(text: str) -> list:
    return [d for d in check_text(text).diagnostics if d.code == "limit"]


def test_a_schedule_every_millisecond_for_a_day_is_refused_at_its_window():
    (d,) = limits(scenario("measure m from T0 to T0 + 24 h every 1 ms {\n  range gs { sigma 10 m }\n"
                           "  range_rate gs { sigma 1 mm/s }\n}"))
    n = 24 * 3600 / 1e-3 + 1  # epochs T0, T0 + 1 ms, ..., T0 + 24 h
    assert d.severity == "error" and (d.span.line, d.span.column) == (7, 11)
    assert d.message.startswith(f"schedule 'm' predicts {2 * n:.4g} measurements ({n:.4g} epochs x 2 types")


def test_the_measurement_limit_is_exact():
    step = 86400 / (guards.MAX_MEASUREMENTS - 1)  # MAX_MEASUREMENTS epochs from T0 to T0 + 24 h
    at_limit = scenario(f"measure m from T0 to T0 + 24 h every {step!r} s {{ range gs {{ sigma 10 m }} }}")
    assert limits(at_limit) == []
    over = scenario(f"measure m from T0 to T0 + 24 h every {step!r} s {{ range gs {{ sigma 10 m }}; "
                    "range_rate gs { sigma 1 mm/s } }")
    (d,) = limits(over)
    assert "predicts 2e+06 measurements" in d.message


def test_too_many_samples_are_refused_at_the_number():
    (d,) = limits(scenario("montecarlo { samples 1000000000000 }"))
    assert d.message == "1,000,000,000,000 Monte Carlo samples: at most 1,000,000 are allowed"
    assert (d.span.line, d.span.column) == (7, 14)
    assert limits(scenario(f"montecarlo {{ samples {guards.MAX_SAMPLES} }}")) == []


def test_a_microsecond_state_step_and_too_many_state_records_are_refused():
    (d,) = limits(scenario("output { state_step 1e-6 s }"))
    assert d.message == "state_step 1e-06 s is below the smallest allowed, 1 ms" and d.span.line == 7
    (d,) = limits(scenario("output { state_step 10 ms }"))
    assert f"predicts {86400 / 0.01:.4g} state records" in d.message  # a day known before the run
    assert limits(scenario("output { state_step 0.0864 s }")) == []  # exactly 1,000,000


def test_a_finite_burn_with_a_tiny_thrust_is_refused_with_its_burn_time():
    (d,) = limits(scenario("maneuver b at T0 + 1 h { dv [1, 0, 0] m/s; model finite; engine tiny }",
                           "; engine tiny { isp 300 s; thrust 1e-12 N }"))
    c = 9.80665 * 300  # m/s
    t_b = 500 * (1 - math.exp(-1 / c)) / (1e-12 / c)  # rocket-equation propellant over the flow
    assert d.severity == "error" and (d.span.line, d.span.column) == (7, 58)
    assert d.message.startswith(f"the finite burn of 'b' lasts at least {t_b:.4g} s")


def test_a_finite_burn_of_days_is_a_warning_and_of_minutes_nothing():
    text = scenario("maneuver b at T0 + 1 h { dv [100, 0, 0] m/s; model finite; engine small }",
                    "; engine small { isp 300 s; flow 1e-4 kg/s }")
    (d,) = limits(text)
    t_b = 500 * (1 - math.exp(-100 / (9.80665 * 300))) / 1e-4
    assert d.severity == "warning" and f"{t_b:.4g} s" in d.message and t_b > 86400
    assert limits(text.replace("1e-4 kg/s", "1 kg/s")) == []


def test_a_pulse_train_of_too_many_pulses_is_refused():
    (d,) = limits(scenario("maneuver p at T0 + 2 h { dv [100, 0, 0] m/s; model pulse_train; "
                           "pulse { thrust 1e-6 N; duration 1 s; spacing 2 s } }"))
    n = math.floor(0.1 / (1e-9 * 1 / 500)) + 1  # STEAP (4.60)-(4.61), km/s and kN
    assert d.message.startswith(f"the pulse train of 'p' needs {n:.4g} pulses")


def test_mis_run_refuses_before_starting(tmp_path):
    path = tmp_path / "s.mis"
    text = scenario("montecarlo { samples 1000000000000 }\noutput { state_step 1e-6 s }")
    path.write_text(text, encoding="utf-8")
    r = subprocess.run([str(MIS), "run", str(path), "--mode", "montecarlo", "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "s.mis:7:14: error: 1,000,000,000,000 Monte Carlo samples" in r.stderr
    assert "s.mis:8:10: error: state_step" in r.stderr and not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, started", [(["--workers", "8"], 2),
                                           (["--workers", "8", "--force-workers"], 8),
                                           (["--workers", "1"], 1)])
def test_workers_are_capped_at_the_cores_unless_forced(tmp_path, monkeypatch, args, started):
    """Through the CLI, with the sample pool replaced by a recorder (the cap is the CLI's)."""
    seen = {}

    def run_montecarlo(scenario, out, **kw):
        seen.update(kw)
        return SimpleNamespace(status="ok", events=[], warnings=[], consistency=None)

    monkeypatch.setattr("mis.interpreter.montecarlo.executor.default_workers", lambda: 2)
    monkeypatch.setattr("mis.interpreter.run.execute.run_montecarlo", run_montecarlo)
    path = tmp_path / "s.mis"
    path.write_text(scenario().replace("i 10 deg }", "i 10 deg }\n  covariance diag(1 km, 1 km, 1 km, 1 m/s, "
                                       "1 m/s, 1 m/s)"), encoding="utf-8")
    r = CliRunner().invoke(cli.app, ["run", str(path), "--mode", "montecarlo", "--samples", "4", *args])
    assert r.exit_code == 0, r.output
    assert seen["workers"] == started
    assert ("capped at the 2 core(s)" in r.output) == (started == 2)
    r = CliRunner().invoke(cli.app, ["run", str(path), "--mode", "montecarlo", "--samples", "10000000"])
    assert r.exit_code == 2 and "--samples 10,000,000: at most 1,000,000" in r.output
