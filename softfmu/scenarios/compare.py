"""The adaptive controller against fixed-gain baselines, every controller given the same wrong
model (each physical parameter off by a factor, 1.5 = +50 % by default).

Baseline gains are derived from the scenario's Slotine–Li gains so that every controller has
the same bandwidth: PD (τ = A⁻¹ K_d σ, no model at all) and PD+ use Λ and K_d as they are;
computed torque K_p = Λ², K_v = 2Λ (critically damped error dynamics at rate Λ); LQR weighs
position errors by K_d Λ and velocity errors by K_d, with R = 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..sim.metrics import error_norm
from .scenario import load

CONTROLLERS = ("slotine_li", "pd", "pd_plus", "computed_torque", "lqr")


def baseline_gains(kind: str, lam: np.ndarray, kd: np.ndarray) -> dict[str, Any]:
    if kind == "pd":
        return {"Lambda": lam.tolist(), "Kd": kd.tolist()}
    if kind == "pd_plus":
        return {"Lambda": lam.tolist(), "Kd": kd.tolist()}
    if kind == "computed_torque":
        return {"Kp": (lam**2).tolist(), "Kv": (2 * lam).tolist()}
    if kind == "lqr":
        return {"Q_q": (kd * lam).tolist(), "Q_qd": kd.tolist(), "R": 1.0}
    raise ParameterError(f"Baseline must be pd, pd_plus, computed_torque or lqr, got {kind!r}.")


def compare(
    name: str,
    variants: Sequence[str] = (),
    error: float = 1.5,
    controllers: Sequence[str] = CONTROLLERS,
    overrides: dict[str, Any] | None = None,
    traces: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
) -> list[dict[str, Any]]:
    """One row per controller: metrics of the scenario run with the nominal model off by
    ``error`` (a factor on every physical parameter but gravity).  With ``traces``, each run's
    (t, ‖e(t)‖₂, max |τ(t)|) is put there under the controller's name (the figure)."""
    base = load(name, variants, {**(overrides or {}), "controller.nominal_error": error})
    adaptive = base.controller()
    lam = np.asarray(getattr(adaptive, "Lambda"), dtype=float)  # noqa: B009
    kd = np.asarray(getattr(adaptive, "Kd"), dtype=float)  # noqa: B009
    rows = []
    for kind in controllers:
        sc = base if kind == "slotine_li" else base.with_controller(kind, **baseline_gains(kind, lam, kd))
        try:
            res = sc.run()
            m = sc.metrics(res).as_dict()
            if traces is not None:
                tau = np.abs(np.asarray(res["controller.tau"], dtype=float))
                traces[kind] = (np.asarray(res.t), error_norm(res), tau.max(axis=1, initial=0.0))
            rows.append({"controller": kind, "status": res.status, "message": res.message, **m})
        except Exception as exc:  # a baseline that cannot even be designed is a result too
            rows.append({"controller": kind, "status": "failed", "message": str(exc)})
    return rows


def markdown_table(rows: list[dict[str, Any]], q_unit: str = "SI", tau_unit: str = "SI") -> str:
    """The rows as a Markdown table, each column with its unit (``q_unit``: the coordinates',
    e.g. "rad and m combined"; ``tau_unit``: the inputs', e.g. "N·m and N")."""
    out = [
        f"| controller | status | RMS e before the disturbance [{q_unit}] | RMS e after it [{q_unit}] "
        f"| max ‖π̂‖ [SI, per product] | max abs τ [{tau_unit}] |",
        "|---|---|---|---|---|---|",
    ]

    def f(r: dict[str, Any], key: str) -> str:
        v = r.get(key)
        if r.get("status") != "ok" and key.startswith("rms"):
            return "–"  # a diverged run's partial windows are not comparable
        return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.4g}"

    for r in rows:
        out.append(
            f"| {r['controller']} | {r['status']} | {f(r, 'rms_e')} | {f(r, 'rms_e_dist')} | "
            f"{f(r, 'pi_hat_max')} | {f(r, 'tau_peak')} |"
        )
    return "\n".join(out)
