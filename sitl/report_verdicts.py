"""How the report states a run: values as text, a run's outcome in words, and the claims
about FLCT against PID checked from the numbers of one scenario."""

from __future__ import annotations

import math
from typing import Any

from sitl import tables
from sitl.report_runs import CTRL_LABEL, TAIL_S, Outcome


def fmt(v: Any, spec: str = "{:.3f}") -> str:
    """A value as report text: '-' for a missing or non-finite number, 'yes'/'no' for a flag."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and not math.isfinite(v):
        return "-"
    return tables.fmt(v, spec)


def flags(o: Outcome) -> str:
    if o.error:
        return f"error: {o.error}"
    ev = [k for k in ("slid", "detached", "tipped", "track_slip") if o.get(k)]
    return ("completed" if o.get("completed") else "ended early") + (f" ({', '.join(ev)})" if ev else "")


# Rows of the per-scenario tables: (label, metric key, format).
METRIC_ROWS = (
    ("completed", "completed", "{}"),
    ("settling time (s)", "settling_time_s", "{:.2f}"),
    ("distance to settle (m)", "_settle_dist_m", "{:.2f}"),
    ("overshoot (m)", "overshoot_m", "{:.4f}"),
    ("lateral RMS after settling (m)", "lateral_rms_m", "{:.5f}"),
    ("lateral max after settling (m)", "lateral_max_m", "{:.5f}"),
    ("heading RMS after settling (deg)", "heading_rms_deg", "{:.3f}"),
    (f"max abs ey over the last {TAIL_S:g} s (m)", "_tail_ey_max_m", "{:.4f}"),
    (f"max abs e_psi over the last {TAIL_S:g} s (deg)", "_tail_epsi_max_deg", "{:.2f}"),
    ("min pressure margin dp - dp_min (Pa)", "min_pressure_margin_pa", "{:.0f}"),
    ("pressure deviation RMS dp - set-point (Pa)", "pressure_dev_rms_pa", "{:.1f}"),
    ("fan effort mean (n/n_max)^3", "fan_effort", "{:.4f}"),
    ("sprocket saturation share", "saturated_share", "{:.3f}"),
)


def _less(a: float | None, b: float | None, what_a: str = "FLCT", what_b: str = "PID",
          missing: str = "has no value") -> str:
    """'yes' if a < b, 'no' if a > b, 'tie'; a missing number counts as worse."""
    if a is None and b is None:
        return "n/a (" + ("neither settles" if missing == "does not settle" else "neither has a value") + ")"
    if a is None:
        return f"no ({what_a} {missing})"
    if b is None:
        return f"yes ({what_b} {missing})"
    if a == b:
        return "tie"
    return "yes" if a < b else "no"


def _add(answer: str, detail: str) -> str:
    """Append a detail to an answer, inside its parenthesis if it has one."""
    if answer.endswith(")"):
        return answer[:-1] + "; " + detail + ")"
    return f"{answer} ({detail})"


def verdicts(name: str, f: Outcome, p: Outcome, paper: dict[str, Any]) -> list[tuple[str, str]]:
    """Claims checked from the numbers of one scenario: (claim, answer)."""
    out: list[tuple[str, str]] = []
    ts_f, ts_p = f.get("settling_time_s"), p.get("settling_time_s")
    out.append(("FLCT settles faster than PID",
                _add(_less(ts_f, ts_p, missing="does not settle"),
                     f"FLCT {fmt(ts_f, '{:.2f}')} s, PID {fmt(ts_p, '{:.2f}')} s")))
    ov_f, ov_p = f.get("overshoot_m"), p.get("overshoot_m")
    out.append(("FLCT smaller overshoot than PID",
                _add(_less(ov_f, ov_p), f"FLCT {fmt(ov_f, '{:.4f}')} m, PID {fmt(ov_p, '{:.4f}')} m")))
    r_f, r_p = f.get("lateral_rms_m"), p.get("lateral_rms_m")
    if r_f is None or r_p is None:
        ans = "n/a (" + ", ".join(f"{CTRL_LABEL[o.controller]} does not settle" for o in (f, p)
                                  if o.get("lateral_rms_m") is None) + ")"
    else:
        ans = _add(_less(r_f, r_p), f"FLCT {r_f * 1000:.2f} mm, PID {r_p * 1000:.2f} mm")
    out.append(("FLCT lower post-settling lateral RMS than PID", ans))
    d_f, d_p = f.get("pressure_dev_rms_pa"), p.get("pressure_dev_rms_pa")
    out.append(("FLCT holds the pressure set-point closer than PID (RMS of dp - set-point)",
                _add(_less(d_f, d_p), f"FLCT {fmt(d_f, '{:.1f}')} Pa, PID {fmt(d_p, '{:.1f}')} Pa")))
    pts = paper.get("settling_time_s")
    if pts is not None:
        if ts_f is None:
            ans = f"no (FLCT does not settle; paper about {pts:g} s)"
        else:
            ans = ("yes" if ts_f <= pts else "no") + f" (FLCT {ts_f:.2f} s against the paper's about {pts:g} s)"
        out.append(("FLCT settles within the paper's reported time", ans))
    for o in (f, p):
        if o.error or not o.get("completed"):
            out.append((f"{CTRL_LABEL[o.controller]} completes the run", f"no: {flags(o)}"))
    return out

