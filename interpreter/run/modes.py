"""The run mode as a typed strategy: which layers a run carries besides the nominal, and what
each layer does at the points every handler shares (DESIGN-NOTES: a mode is a choice of layers).

- `NominalMode` (NOMNAL): the targeted nominal only.
- `CovarianceMode` (ERRAN): plus the covariance layer (knowledge P_K, control P_C, and with a
  `world actual` the generalized covariance's actual moments).
- `SampleMode` (SIMUL, one sample of a Monte Carlo): plus the sample layer, an actual world
  flown against the filter's estimate.
- `OdMode` (orbit determination): the nominal flown from the state estimated, at the initial
  event, from the scenario's tracking data (interpreter/navigation/od.py).

Handlers ask the strategy (`ctx.strategy`) instead of testing which layers are set: the state a
guidance law acts on, what onboard sensors see, what an impulse does to the other layers, what
an event reports of them. The layers themselves are interpreter/navigation/.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mis.interpreter.navigation.covariance import CovarianceLayer
    from mis.interpreter.navigation.simulation import SampleLayer


class NominalMode:
    """Nominal mode: the nominal layer alone; every question has the nominal's answer."""

    name = "nominal"
    nav: CovarianceLayer | None = None
    sample: SampleLayer | None = None

    @property
    def linearized(self) -> bool:
        """Whether the run carries STMs and linear policies (a covariance layer exists)."""
        return False

    def covariance(self) -> CovarianceLayer | None:
        """The covariance layer once started (an initial covariance has been given), else None."""
        return None

    def estimate(self, x: np.ndarray) -> np.ndarray:
        """The state a guidance law acts on: the filter's estimate in a sample, else the nominal."""
        return x

    def actual_state(self, x: np.ndarray) -> np.ndarray:
        """The state onboard sensors see: the actual one in a sample, else the nominal."""
        return x

    def estimated_deviation(self, x: np.ndarray) -> np.ndarray | None:
        """δX̂, the estimated deviation from the targeted nominal x; None without a filter in the loop."""
        return None

    def reference(self, x: np.ndarray) -> np.ndarray:
        """The targeted reference the nominal x is a re-centring of (SampleLayer.offset): x itself
        outside a sample."""
        return x

    @property
    def rng(self) -> np.random.Generator | None:
        """The sample's generator (measurement noise, execution errors); None outside a sample."""
        return None

    def actual_now(self) -> tuple[np.ndarray, Any] | None:
        """The actual state now and the actual world's propagator, in a sample; None otherwise."""
        return None

    def actual_propagator(self, propagator: Any) -> Any:
        return propagator

    od: dict[str, Any] | None = None  # the `od` block of summary.json (od mode)

    def start(self, et: float, x: np.ndarray, p0: np.ndarray) -> dict[str, Any]:
        """An initial state with a covariance: start the layers; what the event reports of them."""
        return {}

    def initial(self, et: float, x: np.ndarray, p0: np.ndarray | None) -> tuple[np.ndarray, dict[str, Any]]:
        """The state an initial event starts the run from (x as written, or od mode's estimate from
        it), and what the event reports of the layers."""
        return x, ({} if p0 is None else self.start(et, x, p0))

    def impulse(self, dv: np.ndarray) -> dict[str, Any]:
        """A commanded impulse dv on the nominal: what it does to the other layers, and their report."""
        return {}

    def retarget(self, x: np.ndarray) -> np.ndarray:
        """The nominal after a correction: re-targeted to the estimate in a sample (7.6)-(7.7)."""
        return x

    def report(self, x: np.ndarray) -> dict[str, Any]:
        """What an event reports of the layers at the nominal state x (covariance, simulation)."""
        return {}

    def recenter(self) -> dict[str, Any]:
        """SIMUL's quasi-linear re-centring (6.14) of the nominal on the estimate: its shift, if any."""
        return {}

    def advance(self, t0: float, t1: float, phi_a: np.ndarray) -> None:
        """The sample layer along the covariance layer's step (its augmented STM phi_a)."""

    def midcourse(self, policy: Any, x: np.ndarray, dv: np.ndarray, model: Any) -> dict[str, Any]:
        """SIMUL's guidance quantities (7.51)-(7.61) of a correction dv commanded at the nominal x."""
        return {}

    def label(self, ctx: Any, record: dict[str, Any]) -> dict[str, Any]:
        """An event's record with each orbit number saying what it is (actual, estimated, error)."""
        return record

    def label_final(self, ctx: Any, final: dict[str, Any]) -> dict[str, Any]:
        """The run's final state, labelled as `label` does."""
        return final

    def summary(self, ctx: Any, v: Any) -> dict[str, Any] | None:
        """The `simulation` block of summary.json: the sample's consistency and errors."""
        return None


class CovarianceMode(NominalMode):
    """Covariance mode: the nominal and the covariance layer."""

    name = "covariance"

    def __init__(self, nav: CovarianceLayer):
        self.nav = nav

    @property
    def linearized(self) -> bool:
        return True

    def covariance(self) -> CovarianceLayer | None:
        return self.nav if self.nav.started else None

    def covariance_record(self, et: float, x: np.ndarray) -> dict[str, Any]:
        """The `/covariance` record of the vehicle at `et` (nominal state `x`)."""
        return self.nav.record(et)

    def _sigmas(self) -> dict[str, Any]:
        out = self.nav.state_sigmas()
        actual = self.nav.actual
        if actual is not None and actual.started:  # the generalized covariance's actual moments
            out["actual"] = actual.sigmas()
        return out

    def start(self, et: float, x: np.ndarray, p0: np.ndarray) -> dict[str, Any]:
        self.nav.start(p0)
        self.nav.skip_before(et)
        return {"covariance": self._sigmas()}

    def impulse(self, dv: np.ndarray) -> dict[str, Any]:
        if self.nav.actual is not None:  # the actual statistics of the execution errors
            self.nav.actual.impulse(dv)
        return {}

    def report(self, x: np.ndarray) -> dict[str, Any]:
        return {"covariance": self._sigmas()} if self.nav.started else {}


class SampleMode(CovarianceMode):
    """Simulate mode (one sample): the nominal, the covariance layer and the actual world."""

    name = "simulate"

    def __init__(self, nav: CovarianceLayer, sample: SampleLayer):
        super().__init__(nav)
        self.sample = sample

    def estimate(self, x: np.ndarray) -> np.ndarray:
        return x + self.sample.dx_hat[:6]

    def covariance_record(self, et: float, x: np.ndarray) -> dict[str, Any]:
        """With the simulated truth: the estimation error x̂ − x (STEAP (6.13)), which the σ beside it
        should bound (`estimation_error_<vehicle>` plot)."""
        record = self.nav.record(et)
        if self.sample.x_actual is not None:
            err = self.sample.deviations(x)["estimation_error"]
            record["estimation_error_r_km"], record["estimation_error_v_km_s"] = err["r_km"], err["v_km_s"]
        return record

    def actual_state(self, x: np.ndarray) -> np.ndarray:
        return self.sample.x_actual

    def estimated_deviation(self, x: np.ndarray) -> np.ndarray | None:
        return self.sample.reference_deviations(x)[1]

    def reference(self, x: np.ndarray) -> np.ndarray:
        return x - self.sample.offset

    @property
    def rng(self) -> np.random.Generator | None:
        return self.sample.rng

    def actual_now(self) -> tuple[np.ndarray, Any] | None:
        if self.sample.x_actual is None:
            return None
        return self.sample.x_actual, self.sample.actual_propagator

    def actual_propagator(self, propagator: Any) -> Any:
        return self.sample.actual_propagator

    def start(self, et: float, x: np.ndarray, p0: np.ndarray) -> dict[str, Any]:
        out = super().start(et, x, p0)
        out["actual"] = self.sample.start(et, x, p0)
        return out

    def impulse(self, dv: np.ndarray) -> dict[str, Any]:
        if self.sample.x_actual is None:
            return {}
        return self.sample.impulse(dv, None)  # the actual impulse, with execution errors

    def retarget(self, x: np.ndarray) -> np.ndarray:
        return x + self.sample.retargeted()  # δX̂ = 0 on the re-targeted nominal

    def report(self, x: np.ndarray) -> dict[str, Any]:
        out = super().report(x)
        if self.sample.x_actual is not None:
            out["simulation"] = self.sample.deviations(x)
        return out

    def recenter(self) -> dict[str, Any]:
        return self.sample.recenter()

    def label(self, ctx: Any, record: dict[str, Any]) -> dict[str, Any]:
        from mis.interpreter.navigation.simulation import label_record

        return label_record(ctx, record)

    def label_final(self, ctx: Any, final: dict[str, Any]) -> dict[str, Any]:
        from mis.interpreter.navigation.simulation import label_final

        return label_final(ctx, final)

    def summary(self, ctx: Any, v: Any) -> dict[str, Any] | None:
        from mis.interpreter.navigation.simulation import simulation_summary

        return simulation_summary(ctx, v) if self.sample.x_actual is not None else None

    def advance(self, t0: float, t1: float, phi_a: np.ndarray) -> None:
        self.sample.advance(t0, t1, phi_a)

    def midcourse(self, policy: Any, x: np.ndarray, dv: np.ndarray, model: Any) -> dict[str, Any]:
        """To first order about the nominal (the policy's η); the execution error drawn here is the
        one the actual impulse then gets (sample.pending_ddv)."""
        from mis.stdlib import guidance
        from mis.stdlib.execution import sample_execution_errors

        if policy is None:
            return {}
        sample = self.sample
        dx_actual, dx_estimate = sample.reference_deviations(x)
        ddv_model = sample.actual_execution() or model
        ddv = sample_execution_errors(dv, ddv_model, sample.rng) if ddv_model is not None and np.any(dv) \
            else np.zeros(3)
        sg = guidance.simul_guidance(policy, dx_actual, dx_estimate, ddv)
        sample.pending_ddv = ddv
        names = guidance.QUANTITIES[policy.name]
        return {"dv_perfect_m_s": float(np.linalg.norm(sg.dv_perfect) * 1e3),
                "dv_nav_error_m_s": float(np.linalg.norm(sg.dv_nav_error) * 1e3),
                "target_errors": {grp: {n: float(val) for n, val in zip(names, vec, strict=True)}
                                  for grp, vec in (("nav", sg.eps_nav), ("ex", sg.eps_ex), ("tot", sg.eps_tot))}}


class OdMode(NominalMode):
    """Orbit determination mode: at the initial event, the batch estimate from the tracking data
    (its a priori the event's state and covariance) replaces the state; the run flies on from it."""

    name = "od"

    def __init__(self, ctx: Any):
        from mis.interpreter.navigation.od import OdLayer

        self.ctx = ctx
        self.layer = OdLayer(ctx)
        self.od = None

    def initial(self, et: float, x: np.ndarray, p0: np.ndarray | None) -> tuple[np.ndarray, dict[str, Any]]:
        from mis.interpreter.navigation import od
        from mis.interpreter.run.context import Failure
        from mis.stdlib.orbit_determination import OdError

        name = self.ctx.vehicle.name
        problem = self.layer.check_arc(et)
        if problem is not None or p0 is None:
            raise Failure(problem or "od mode needs the a-priori covariance of the initial state", et, name)
        try:
            result, self.od = od.estimate(self.layer, et, x, p0)
        except OdError as e:
            raise Failure(f"orbit determination: {e}", et, name) from None
        for rec in od.residual_records(self.layer.problem(et, x, p0), result):
            for r in getattr(self.ctx, "recorders", ()):
                r.residual(rec["site"], rec)
        sigma = self.od["covariance"]["sigma_total"]
        return result.z[:6].copy(), {"od": {
            "converged": result.converged, "iterations": len(result.history),
            "correction_km": float(np.linalg.norm(result.z[:3] - x[:3])),
            "correction_m_s": float(np.linalg.norm(result.z[3:6] - x[3:6]) * 1e3),
            "sigma_r_km": float(np.sqrt(sum(sigma[n] ** 2 for n in ("x", "y", "z")))),
            "sigma_v_m_s": float(np.sqrt(sum(sigma[n] ** 2 for n in ("vx", "vy", "vz"))) * 1e3),
            "edited": self.od["edited_count"]}}
