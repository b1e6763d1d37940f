"""Plotly figure specifications of the bench, as plain dictionaries (no Plotly Python objects).

Arrays travel as Plotly's typed-array form ``{"dtype": "f4", "bdata": <base64>}``, which
plotly.js decodes without parsing numbers one by one: the response of a 10 s episode is a
few tens of kilobytes and draws in one ``Plotly.react`` call.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..simulate import SIGNAL_UNITS, Trajectory

__all__ = ["ROWS", "best_so_far_figure", "encode", "response_figure"]

#: The panels of the response figure, top to bottom.
ROWS: tuple[str, ...] = ("x1 and reference", "e1", "x3 and x3d", "torque u", "controller signals")
_COLORS = ("#1f5fa8", "#d1495b", "#2a9d8f", "#e9a23b", "#6a4c93", "#8d99ae")
_SIGNAL_COLORS = ("#6a4c93", "#ff7f0e", "#17becf", "#8c564b", "#bcbd22", "#e377c2")
_PINNED = "#9a9a9a"


def encode(values: ArrayLike) -> dict[str, str]:
    """An array as Plotly's typed array (float32, base64)."""
    a = np.ascontiguousarray(np.asarray(values, dtype=np.float64), dtype="<f4")
    return {"dtype": "f4", "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def _line(x: ArrayLike, y: ArrayLike, name: str, axis: int, *, color: str, dash: str = "solid",
          held: bool = False, width: float = 1.6, legend: bool = True) -> dict[str, Any]:
    trace: dict[str, Any] = {
        "type": "scatter", "mode": "lines", "x": encode(x), "y": encode(y), "name": name,
        "xaxis": "x", "yaxis": "y" if axis == 1 else f"y{axis}", "showlegend": legend,
        "line": {"color": color, "dash": dash, "width": width, **({"shape": "hv"} if held else {})},
        "hovertemplate": f"{name}: %{{y:.5g}}<br>t = %{{x:.3f}} s<extra></extra>",
    }
    return trace


def _extra_signals(traj: Trajectory) -> list[str]:
    """The controller's own signals (beyond reference, error, torque and x3d): the FLR outputs Δk, …."""
    return [n for n in traj.signals if n not in ("x1d", "x1d_dot", "e1", "u", "u_cmd", "x3d")]


def _finite(y: np.ndarray) -> bool:
    return bool(np.isfinite(y).any())


def _traces(traj: Trajectory, prefix: str, pinned: bool) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    t, tc = traj.t, traj.t_control
    sig = traj.signals
    if pinned:
        def pin(y: np.ndarray, x: np.ndarray, name: str, axis: int, held: bool) -> None:
            if _finite(y):
                out.append(_line(x, y, f"{prefix}{name}", axis, color=_PINNED, dash="dash", held=held,
                                 width=1.3, legend=axis == 1))
        pin(traj.x1, t, "x1", 1, False)
        pin(sig["e1"], tc, "e1", 2, True)
        pin(traj.x3, t, "x3", 3, False)
        pin(sig["u"], tc, "u", 4, True)
        return out
    out.append(_line(t, traj.x1, "x1", 1, color=_COLORS[0]))
    out.append(_line(tc, sig["x1d"], "x1d (reference)", 1, color="#222222", dash="dot", held=True, width=1.2))
    out.append(_line(tc, sig["e1"], "e1", 2, color=_COLORS[1], held=True))
    out.append(_line(t, traj.x3, "x3", 3, color=_COLORS[2]))
    if "x3d" in sig and _finite(sig["x3d"]):
        out.append(_line(tc, sig["x3d"], "x3d", 3, color="#264653", dash="dot", held=True, width=1.2))
    out.append(_line(tc, sig["u"], "u (applied)", 4, color=_COLORS[3], held=True))
    if "u_cmd" in sig and not np.array_equal(sig["u_cmd"], sig["u"]) and _finite(sig["u_cmd"]):
        out.append(_line(tc, sig["u_cmd"], "u (commanded)", 4, color="#9c6644", dash="dot", held=True, width=1.1))
    extra = [n for n in _extra_signals(traj) if np.any(sig[n] != 0.0)]
    for k, name in enumerate(extra):
        out.append(_line(tc, sig[name], name, 5, color=_SIGNAL_COLORS[k % len(_SIGNAL_COLORS)], held=True,
                         width=1.3))
    if not extra:  # the panel (and the time axis under it) exists even when there is nothing to draw
        zero = np.zeros(2)
        out.append(_line(np.array([0.0, traj.config.duration]), zero, "0", 5, color="#c8ccd2", width=1.0,
                         legend=False))
    return out


def response_figure(current: Trajectory, pinned: Trajectory | None = None, pinned_label: str = "",
                    *, height: int = 860) -> dict[str, Any]:
    """The five panels of the bench: x1 and x1d, e1, x3 and x3d, torque, controller signals.

    States are drawn on the integration grid, per-control-step signals held over each
    control period (zero-order hold, as the plant sees them). ``pinned`` is drawn dashed
    in grey in the first four panels.
    """
    data = _traces(current, "", False)
    if pinned is not None:
        data += _traces(pinned, f"{pinned_label}: " if pinned_label else "pinned ", True)
    gap = 0.035
    n = len(ROWS)
    h = (1.0 - gap * (n - 1)) / n
    extra = _extra_signals(current)
    units = {SIGNAL_UNITS.get(k, "") for k in extra}
    titles = ("x1, x1d (rad)", "e1 (rad)", "x3, x3d (rad)", "u (N·m)",
              ("Δk (FLR)" if set(extra) <= {"dkp1", "dkd1", "dkp2", "dkd2"} and extra else "signals")
              + (f" ({units.pop()})" if len(units) == 1 and "" not in units and "1" not in units else ""))
    layout: dict[str, Any] = {
        "height": height, "margin": {"l": 64, "r": 16, "t": 36, "b": 44},
        "uirevision": "bench", "hovermode": "x unified", "plot_bgcolor": "#ffffff",
        "legend": {"orientation": "h", "y": 1.0, "yanchor": "bottom", "x": 0, "font": {"size": 11}},
        "xaxis": {"anchor": f"y{n}", "title": {"text": "t (s)"}, "showgrid": True, "gridcolor": "#ececec",
                  "range": [0.0, float(current.config.duration)], "zeroline": False},
    }
    for i in range(n):
        top = 1.0 - i * (h + gap)
        key = "yaxis" if i == 0 else f"yaxis{i + 1}"
        layout[key] = {"domain": [max(0.0, top - h), top], "title": {"text": titles[i], "font": {"size": 11}},
                       "showgrid": True, "gridcolor": "#ececec", "zerolinecolor": "#cccccc", "anchor": "x"}
    notes: list[dict[str, Any]] = []
    quiet = [k for k in extra if not np.any(current.signals[k] != 0.0)]
    if extra and len(quiet) == len(extra):
        notes.append({"text": f"{', '.join(quiet)}: 0 throughout (no regulator in use)", "xref": "paper",
                      "yref": f"y{n} domain", "x": 0.5, "y": 0.5, "showarrow": False,
                      "font": {"color": "#5f6b7a", "size": 12}})
    if current.diverged:
        t_end = float(current.t[-1]) if current.t.size else 0.0
        notes.append({"text": f"DIVERGED at t = {t_end:.3g} s", "xref": "paper", "yref": "paper",
                      "x": 0.5, "y": 1.0, "showarrow": False, "font": {"color": "#b00020", "size": 14},
                      "bgcolor": "#fde8ea"})
    if notes:
        layout["annotations"] = notes
    return {"data": data, "layout": layout}


def best_so_far_figure(best: Sequence[float], budget: int, *, height: int = 220) -> dict[str, Any]:
    """Best cost so far against the episode number (a tune job's curve)."""
    ys = [v if math.isfinite(v) else None for v in best]
    data = [{"type": "scatter", "mode": "lines+markers", "x": list(range(1, len(ys) + 1)), "y": ys,
             "name": "best J so far", "line": {"color": _COLORS[0], "shape": "hv"}, "marker": {"size": 4},
             "hovertemplate": "episode %{x}: best J %{y:.5g} rad<extra></extra>"}]
    layout = {"height": height, "margin": {"l": 56, "r": 12, "t": 10, "b": 40},
              "xaxis": {"title": {"text": "episode"}, "range": [0.5, max(1, budget) + 0.5]},
              "yaxis": {"title": {"text": "best J (rad)"}, "type": "log"}, "showlegend": False}
    return {"data": data, "layout": layout}
