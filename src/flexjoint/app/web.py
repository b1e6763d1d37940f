"""The Dash application of ``flexjoint app``: layout and callbacks (needs ``flexjoint[app]``).

Every callback reads the page's values through :mod:`flexjoint.app.bench` (validated
numbers and names; nothing the page sends is evaluated or used as a path), catches
flexjoint's errors and shows them next to the control they belong to, so a bad entry
never reaches the server as a traceback and the server keeps serving.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dash import ALL, MATCH, Dash, Input, Output, State, ctx, dcc, html, no_update
from dash.exceptions import PreventUpdate

from ..errors import ConfigError, FlexjointError
from ..plant import PlantParams
from ..scenarios import SCENARIOS
from . import bench
from .bench import bench_controllers
from .figures import best_so_far_figure, response_figure
from .tune import TuneJob, TuneRequest

__all__ = ["TITLE", "create_app"]

#: The page's HTML title.
TITLE = "flexjoint — interactive design bench"
_GROUP_TITLES = {"reference": "Reference", "disturbance": "Disturbance and seed", "simulation": "Simulation",
                 "effects": "Real-machine effects"}
_STUDY_COMPANIONS = ("-wal", "-shm", ".lock")


def _fmt(v: float | None, unit: str = "", digits: int = 6) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    return f"{v:.{digits}g}{(' ' + unit) if unit else ''}"


def _data(**values: str) -> dict[str, Any]:
    """``data-*`` attributes of a component (``server_ms`` -> ``data-server-ms``)."""
    return {f"data-{k.replace('_', '-')}": v for k, v in values.items()}


def _value_text(v: float) -> str:
    return repr(float(v))


def _gain_id(kind: str, controller: str, name: str) -> dict[str, str]:
    return {"type": kind, "controller": controller, "name": name}


def _gain_row(controls: bench.ControllerControls, p: bench.ParameterControl, value: float) -> html.Div:
    c = controls.controller
    slider_style = {} if p.has_slider else {"display": "none"}
    lo = p.lower if p.lower is not None else value - 1.0
    hi = p.upper if p.upper is not None else value + 1.0
    box = f"tuning box [{p.lower:g}, {p.upper:g}]" if p.has_slider else ("fixed in the tuning space" if p.fixed
                                                                          else "no tuning box")
    return html.Div(className="fj-gain", children=[
        html.Div(className="fj-gain-head", children=[
            html.Label(p.name, className="fj-gain-name"),
            html.Span(box, className="fj-hint"),
        ]),
        html.Div(className="fj-gain-controls", children=[
            html.Div(dcc.Slider(id=_gain_id("gain-slider", c, p.name), min=lo, max=hi, step=p.step or 1e-6,
                                value=value, updatemode="drag", marks=None, allow_direct_input=False,
                                className="fj-slider"), className="fj-slider-box", style=slider_style),
            dcc.Input(id=_gain_id("gain-text", c, p.name), type="text", value=_value_text(value), debounce=True,
                      className="fj-text", autoComplete="off", spellCheck=False),
        ]),
        dcc.Store(id=_gain_id("gain-value", c, p.name), data=value),
        html.Div(id=_gain_id("gain-error", c, p.name), className="fj-error", role="alert"),
    ])


def _gains_panel(controls: bench.ControllerControls, values: dict[str, float]) -> list[Any]:
    return [_gain_row(controls, p, values[p.name]) for p in controls.parameters]


def _controller_note(controls: bench.ControllerControls) -> str:
    text = f"family {controls.family}; start values: {controls.defaults_label}"
    return text + (f"; {controls.note}" if controls.note else "")


def _field_row(f: bench.Field) -> html.Div:
    return html.Div(id={"type": "field-row", "key": f.key}, className="fj-field", children=[
        html.Label(f.label, className="fj-field-label"),
        dcc.Input(id={"type": "field", "key": f.key}, type="text", value=f.default, debounce=True,
                  className="fj-text", placeholder=f.hint[:40] if not f.default else "", autoComplete="off",
                  spellCheck=False),
        html.Span(f.unit, className="fj-unit"),
        html.Div(id={"type": "field-error", "key": f.key}, className="fj-error", role="alert"),
        *([html.Div(f.hint, className="fj-hint fj-field-hint")] if f.hint else []),
    ])


def _section(title: str, children: list[Any], **kw: Any) -> html.Section:
    return html.Section(className="fj-section", children=[html.H2(title), *children], **kw)


def _radio(id_: str, options: tuple[str, ...], value: str) -> dcc.RadioItems:
    return dcc.RadioItems(id=id_, options=[{"label": o, "value": o} for o in options], value=value, inline=True,
                          className="fj-radio")


def _badge(status: str, label: str, detail: str, id_: str) -> html.Div:
    return html.Div(id=id_, className=f"fj-badge fj-badge-{status.replace(' ', '-')}",
                    children=[html.Span(label, className="fj-badge-label"),
                              html.Span(detail, className="fj-badge-detail")],
                    **_data(status=status))


def _stability_badge(v: bench.StabilityVerdict) -> html.Div:
    parts = [f"ρ = {r:.4f} ({bench.MAP_NAMES.get(m, m)})" for m, r in v.radius.items()]
    where = f"about x1d = {v.set_point:g} rad"
    detail = ("; ".join(parts) + f", {where}") if parts else v.note
    children = _badge(v.status, v.label, detail, "stability-badge")
    note = html.Div(v.note, className="fj-hint") if v.note and parts else None
    return html.Div([children, note] if note else [children])


def _metrics_table(run: bench.BenchRun, pinned: bench.BenchRun | None, pinned_label: str) -> html.Table:
    m = run.trajectory.metrics
    pm = pinned.trajectory.metrics if pinned is not None else None

    def cell(id_: str, value: float | None, unit: str, digits: int = 6) -> html.Td:
        shown = _fmt(value, unit, digits)
        return html.Td(shown, id=id_, **_data(value="" if value is None else repr(float(value))))

    rows = [("cost J", "cost", m.cost, pm.cost if pm else None, "rad"),
            ("overshoot", "overshoot", m.overshoot_pct, pm.overshoot_pct if pm else None, "%"),
            ("settling time (2 %)", "settling", m.settling_time_s, pm.settling_time_s if pm else None, "s"),
            ("peak |u|", "peak-torque", m.peak_torque, pm.peak_torque if pm else None, "N·m")]
    for key, r in run.stability.radius.items():
        pr = pinned.stability.radius.get(key) if pinned is not None else None
        rows.append((f"ρ, {bench.MAP_NAMES.get(key, key)}", f"rho-{key}", r, pr, ""))
    head = html.Tr([html.Th(""), html.Th(f"current ({run.settings.controller})"),
                    html.Th(pinned_label if pinned is not None else "pinned: off")])
    body = [html.Tr([html.Th(label), cell(f"metric-{key}", cur, unit),
                     cell(f"pinned-{key}", pin, unit) if pinned is not None else html.Td("")])
            for label, key, cur, pin, unit in rows]
    status = "DIVERGED" if m.diverged else "ran to the end"
    body.append(html.Tr([html.Th("episode"), html.Td(status, id="metric-diverged"),
                         html.Td(("DIVERGED" if pm.diverged else "ran to the end") if pm else "")]))
    return html.Table(className="fj-metrics", children=[html.Thead(head), html.Tbody(body)])


class _Bench:
    """What the callbacks share: the plant, the app's folder, the tune job, cached controls."""

    def __init__(self, plant: PlantParams, plant_source: str, folder: Path) -> None:
        self.plant = plant
        self.plant_source = plant_source
        self.folder = folder.resolve()
        self.shown_folder = str(folder)
        self.job = TuneJob()
        self._controls: dict[str, bench.ControllerControls] = {}
        self._lock = threading.Lock()

    def controls(self, controller: Any) -> bench.ControllerControls:
        if not isinstance(controller, str) or controller not in bench_controllers():
            raise ConfigError(f"unknown controller {str(controller)[:40]!r}")
        with self._lock:
            if controller not in self._controls:
                self._controls[controller] = bench.controller_controls(controller)
            return self._controls[controller]

    def folder_ready(self) -> Path:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create the app's folder {str(self.folder)!r}: "
                              f"{exc.strerror or exc}") from None
        return self.folder


def _log_unexpected(where: str) -> str:
    """Print an unexpected error's traceback on the server's standard error; one line for the page."""
    exc = sys.exc_info()[1]
    print(f"flexjoint app: unexpected error in {where}:", file=sys.stderr)
    traceback.print_exc(file=sys.stderr)
    return f"unexpected error ({type(exc).__name__}: {' '.join(str(exc).split())[:200]}); the server log has details"


def _values_from(inputs: list[dict[str, Any]]) -> tuple[str | None, dict[str, Any]]:
    """Controller and parameter values from the gain stores' callback inputs."""
    controllers = {item["id"]["controller"] for item in inputs}
    if len(controllers) != 1:
        return None, {}
    return controllers.pop(), {item["id"]["name"]: item.get("value") for item in inputs}


def _fields_from(inputs: list[dict[str, Any]]) -> dict[str, Any]:
    return {item["id"]["key"]: item.get("value") for item in inputs}


def _layout_factory(b: _Bench, controller: str) -> Callable[[], html.Div]:
    def layout() -> html.Div:
        controls = b.controls(controller)
        names = bench_controllers()
        defaults = {f.key: f.default for f in bench.FIELDS}
        groups: dict[str, list[Any]] = {g: [] for g in _GROUP_TITLES}
        for f in bench.FIELDS:
            groups[f.group].append(_field_row(f))
        certify = []
        if bench.certificate_available():
            certify = [html.Div(className="fj-certify", children=[
                html.Button("Certify these gains", id="certify", className="fj-button", n_clicks=0),
                html.Div(id="certificate", className="fj-certificate",
                         children=html.Span("the certificate solves LMIs for the regulators' whole output box; "
                                            "press to compute it", className="fj-hint")),
            ])]
        return html.Div(className="fj-app", children=[
            html.Header(className="fj-header", children=[
                html.H1(["flexjoint", html.Span(" interactive design bench", className="fj-subtitle")]),
                html.Div(f"plant: {b.plant_source} (m = {b.plant.m:g} kg, k = {b.plant.k:g} N·m/rad, "
                         f"I_m = {b.plant.I_m:g} kg·m²); studies and gains files go to {b.shown_folder}/",
                         className="fj-hint"),
            ]),
            html.Div(className="fj-body", children=[
                html.Div(className="fj-controls", children=[
                    _section("Controller", [
                        dcc.Dropdown(id="controller", options=[{"label": n, "value": n} for n in names],
                                     value=controller, clearable=False, searchable=False, className="fj-dropdown"),
                        html.Div(_controller_note(controls), id="controller-note", className="fj-hint"),
                        html.Div(id="controller-error", className="fj-error", role="alert"),
                        html.Button("Reset to the start values", id="reset-gains", className="fj-button", n_clicks=0),
                    ]),
                    _section("Gains", [html.Div(_gains_panel(controls, controls.defaults()), id="gains-panel")]),
                    _section(_GROUP_TITLES["reference"], [_radio("ref_kind", bench.REFERENCE_KINDS, "step"),
                                                          *groups["reference"]]),
                    _section(_GROUP_TITLES["disturbance"], [
                        dcc.Dropdown(id="dist_kind", options=[{"label": k, "value": k}
                                                              for k in bench.CHOICES["dist_kind"]],
                                     value="none", clearable=False, searchable=False, className="fj-dropdown"),
                        html.Div(id="dist_redraw-row", children=[
                            html.Span("redraw every ", className="fj-hint"),
                            _radio("dist_redraw", bench.CHOICES["dist_redraw"], "euler"),
                            html.Span(" step", className="fj-hint")]),
                        *groups["disturbance"]]),
                    _section(_GROUP_TITLES["simulation"], [
                        html.Span("integrator", className="fj-field-label"),
                        _radio("integrator", bench.CHOICES["integrator"], "euler"),
                        html.Div(id="choice-error", className="fj-error", role="alert"),
                        *groups["simulation"]]),
                    _section(_GROUP_TITLES["effects"], [
                        html.Label("preset", className="fj-field-label", htmlFor="preset"),
                        dcc.Dropdown(id="preset", options=[{"label": s, "value": s} for s in SCENARIOS],
                                     value=None, placeholder="fill in a named scenario…", clearable=True,
                                     searchable=False, className="fj-dropdown"),
                        html.Div(id="preset-error", className="fj-error", role="alert"),
                        html.Div("noise: standard deviation of the measured state (after it, the encoder rounds "
                                 "x1 and x3 to its resolution; 0: none); delay: the torque computed at t_n acts "
                                 "from t_n+delay; model ×: the controller's model of the plant, a factor on the "
                                 "true value", className="fj-hint"),
                        *groups["effects"]]),
                ]),
                html.Div(className="fj-views", children=[
                    html.Div(className="fj-top", children=[
                        html.Div(id="stability", className="fj-stability"),
                        *certify,
                        html.Div(id="metrics"),
                        html.Div(className="fj-pin", children=[
                            html.Button("Pin current gains", id="pin-current", className="fj-button", n_clicks=0),
                            html.Button("Pin the start values", id="pin-published", className="fj-button", n_clicks=0),
                            dcc.Checklist(id="show-pinned", options=[{"label": " show pinned", "value": "on"}],
                                          value=["on"], inline=True),
                            html.Span(id="timing", className="fj-hint"),
                        ]),
                    ]),
                    dcc.Graph(id="response", config={"displaylogo": False, "responsive": True},
                              className="fj-graph"),
                    _section("Tune", [
                        html.Div(className="fj-row", children=[
                            html.Label("budget", htmlFor="tune-budget", className="fj-field-label"),
                            dcc.Input(id="tune-budget", type="text", value="30", debounce=False, className="fj-text"),
                            html.Label("study seed", htmlFor="tune-seed", className="fj-field-label"),
                            dcc.Input(id="tune-seed", type="text", value="0", debounce=False, className="fj-text"),
                            html.Label("study", htmlFor="tune-study", className="fj-field-label"),
                            dcc.Input(id="tune-study", type="text", value="", debounce=False, className="fj-text wide",
                                      placeholder="blank: a new name"),
                        ]),
                        html.Div(className="fj-row", children=[
                            html.Button("Tune", id="tune-start", className="fj-button fj-primary", n_clicks=0),
                            html.Button("Cancel", id="tune-cancel", className="fj-button", n_clicks=0),
                            html.Button("Apply best gains", id="tune-apply", className="fj-button", n_clicks=0,
                                        disabled=True),
                            html.Progress(id="tune-progress", value="0", max="30", className="fj-progress"),
                            html.Span(id="tune-count", className="fj-hint"),
                        ]),
                        html.Div(id="tune-status", className="fj-status", role="status"),
                        html.Code(id="tune-command", className="fj-command"),
                        dcc.Graph(id="tune-curve", figure=best_so_far_figure([], 30),
                                  config={"displaylogo": False, "displayModeBar": False}, className="fj-curve"),
                        dcc.Interval(id="tune-poll", interval=400, disabled=not b.job.progress().active),
                    ]),
                    _section("Export gains", [
                        html.Div(className="fj-row", children=[
                            html.Label("file", htmlFor="export-name", className="fj-field-label"),
                            dcc.Input(id="export-name", type="text", value="", debounce=False,
                                      className="fj-text wide", placeholder=f"gains-{controller}.toml"),
                            dcc.Checklist(id="export-overwrite", options=[{"label": " overwrite", "value": "yes"}],
                                          value=[], inline=True),
                            html.Button("Export gains", id="export", className="fj-button", n_clicks=0),
                        ]),
                        html.Div(id="export-status", className="fj-status", role="status"),
                    ]),
                ]),
            ]),
            dcc.Store(id="pinned", data=None),
            dcc.Store(id="field-defaults", data=defaults),
        ])

    return layout


def create_app(
    *, plant: PlantParams | None = None, plant_source: str = "paper", folder: str | Path = "flexjoint-app",
    controller: str = "fuzzy-fuzzy",
) -> Dash:
    """The Dash application of the bench (not yet serving; see :func:`flexjoint.app.serve`).

    Parameters
    ----------
    plant : PlantParams, optional
        The nominal plant (the paper's by default).
    plant_source : str
        How the plant was given (``"paper"`` or its file), shown on the page and passed
        to ``flexjoint tune``.
    folder : str or Path
        Where studies and exported gains go (created when first written to).
    controller : str
        Controller shown first.

    Returns
    -------
    dash.Dash
        With ``app.bench_job`` (the :class:`~flexjoint.app.tune.TuneJob`) to stop on exit.
    """
    import inspect

    b = _Bench(plant or PlantParams(), str(plant_source), Path(folder))
    b.controls(controller)  # an unknown controller is an error before anything serves
    kwargs: dict[str, Any] = {"title": TITLE, "update_title": None, "serve_locally": True,
                              "assets_folder": str(Path(__file__).with_name("assets")),
                              "suppress_callback_exceptions": True}
    accepted = inspect.signature(Dash.__init__).parameters
    if "enable_mcp" in accepted:
        kwargs["enable_mcp"] = False
    app = Dash(__name__, **kwargs)
    app.layout = _layout_factory(b, controller)
    app.server.config["MAX_CONTENT_LENGTH"] = 1 << 20
    _register(app, b)
    app.bench_job = b.job  # type: ignore[attr-defined]
    return app


def _register(app: Dash, b: _Bench) -> None:
    gain_values = Input({"type": "gain-value", "controller": ALL, "name": ALL}, "data")
    field_values = Input({"type": "field", "key": ALL}, "value")
    choice_inputs = [Input("ref_kind", "value"), Input("dist_kind", "value"), Input("dist_redraw", "value"),
                     Input("integrator", "value")]

    def form_states() -> list[State]:
        return [State({"type": "gain-value", "controller": ALL, "name": ALL}, "data"),
                State({"type": "field", "key": ALL}, "value"),
                State("ref_kind", "value"), State("dist_kind", "value"), State("dist_redraw", "value"),
                State("integrator", "value")]

    def read_form(gains: list[dict[str, Any]], fields: list[dict[str, Any]], choices: list[Any]) -> bench.FormResult:
        controller, values = _values_from(gains)
        picked = dict(zip(("ref_kind", "dist_kind", "dist_redraw", "integrator"), choices, strict=True))
        return bench.parse_form(controller, values, _fields_from(fields), picked, plant=b.plant)

    # ------------------------------------------------------------ controller → gains panel
    @app.callback(
        Output("gains-panel", "children"), Output("controller-note", "children"),
        Output("controller-error", "children"), Output("controller", "value"),
        Input("controller", "value"), Input("reset-gains", "n_clicks"), Input("tune-apply", "n_clicks"),
        prevent_initial_call=True,
    )
    def render_gains(controller: Any, _reset: Any, _apply: Any) -> tuple[Any, ...]:
        try:
            switch: Any = no_update
            values: dict[str, float] | None = None
            if ctx.triggered_id == "tune-apply":
                p = b.job.progress()
                if not p.best_params:
                    return no_update, no_update, "no best gains yet", no_update
                if p.controller != controller:
                    switch = controller = p.controller
                values = b.controls(controller).defaults()
                values.update({k: v for k, v in p.best_params.items() if k in values})
            controls = b.controls(controller)
            values = values or controls.defaults()
            return _gains_panel(controls, values), _controller_note(controls), "", switch
        except FlexjointError as exc:
            return no_update, no_update, " ".join(str(exc).split()), no_update
        except Exception:
            return no_update, no_update, _log_unexpected("the gains panel"), no_update

    # ------------------------------------------------------------ slider ↔ text box ↔ value
    # A slider move is handled in the browser (no round trip before the redraw): its value,
    # rounded to the slider's grid, becomes the parameter's value and its text. The text box
    # is read on the server when the user submits it (Enter or leaving the box).
    app.clientside_callback(
        """
        function (v, step, held) {
            var nu = window.dash_clientside.no_update;
            if (typeof v !== "number" || !isFinite(v)) { return [nu, nu, nu]; }
            var d = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
            var r = parseFloat(v.toFixed(d));
            if (typeof held === "number" && Math.abs(r - held) <= step / 2) { return [nu, nu, nu]; }
            return [r, String(r), ""];
        }
        """,
        Output({"type": "gain-value", "controller": MATCH, "name": MATCH}, "data", allow_duplicate=True),
        Output({"type": "gain-text", "controller": MATCH, "name": MATCH}, "value", allow_duplicate=True),
        Output({"type": "gain-error", "controller": MATCH, "name": MATCH}, "children", allow_duplicate=True),
        Input({"type": "gain-slider", "controller": MATCH, "name": MATCH}, "value"),
        State({"type": "gain-slider", "controller": MATCH, "name": MATCH}, "step"),
        State({"type": "gain-value", "controller": MATCH, "name": MATCH}, "data"),
        prevent_initial_call=True,
    )

    @app.callback(
        Output({"type": "gain-value", "controller": MATCH, "name": MATCH}, "data", allow_duplicate=True),
        Output({"type": "gain-slider", "controller": MATCH, "name": MATCH}, "value"),
        Output({"type": "gain-error", "controller": MATCH, "name": MATCH}, "children", allow_duplicate=True),
        Input({"type": "gain-text", "controller": MATCH, "name": MATCH}, "n_submit"),
        Input({"type": "gain-text", "controller": MATCH, "name": MATCH}, "n_blur"),
        State({"type": "gain-text", "controller": MATCH, "name": MATCH}, "value"),
        State({"type": "gain-value", "controller": MATCH, "name": MATCH}, "data"),
        prevent_initial_call=True,
    )
    def submit_gain(_submit: Any, _blur: Any, text: Any, held: Any) -> tuple[Any, ...]:
        tid = ctx.triggered_id
        if not isinstance(tid, dict):
            raise PreventUpdate
        try:
            p = b.controls(tid.get("controller")).parameter(str(tid.get("name")))
            v = p.parse(text)
            if isinstance(held, (int, float)) and v == held:
                return no_update, no_update, ""
            return v, (v if p.has_slider else no_update), ""
        except FlexjointError as exc:
            return no_update, no_update, " ".join(str(exc).split())
        except Exception:
            return no_update, no_update, _log_unexpected("a gain")

    # ------------------------------------------------------------ which fields apply
    @app.callback(
        Output({"type": "field-row", "key": ALL}, "style"), Output("dist_redraw-row", "style"),
        Input("ref_kind", "value"), Input("dist_kind", "value"),
    )
    def show_fields(ref_kind: Any, dist_kind: Any) -> tuple[Any, ...]:
        by_key = {f.key: f for f in bench.FIELDS}
        styles = []
        for item in ctx.outputs_list[0]:
            f = by_key[item["id"]["key"]]
            kind = ref_kind if f.group == "reference" else dist_kind if f.group == "disturbance" else None
            styles.append({} if not f.kinds or kind in f.kinds else {"display": "none"})
        return styles, ({} if dist_kind == "uniform" else {"display": "none"})

    # ------------------------------------------------------------ scenario presets
    @app.callback(
        Output({"type": "field", "key": ALL}, "value"), Output("dist_kind", "value"),
        Output("preset-error", "children"),
        Input("preset", "value"), State("field-defaults", "data"),
        prevent_initial_call=True,
    )
    def apply_preset(name: Any, defaults: Any) -> tuple[Any, ...]:
        keys = [item["id"]["key"] for item in ctx.outputs_list[0]]
        if not name:
            raise PreventUpdate
        try:
            values = bench.preset_fields(str(name))
        except FlexjointError as exc:
            return [no_update] * len(keys), no_update, " ".join(str(exc).split())
        group = {f.key: f.group for f in bench.FIELDS}
        out = [values.get(k, defaults.get(k) if group[k] == "effects" else no_update) for k in keys]
        if "dist_kind" not in values:
            out = [no_update if keys[i] == "dist_amplitude" else v for i, v in enumerate(out)]
        return out, values.get("dist_kind", no_update), ""

    # ------------------------------------------------------------ pinned response
    @app.callback(
        Output("pinned", "data"),
        Input("pin-current", "n_clicks"), Input("pin-published", "n_clicks"),
        State({"type": "gain-value", "controller": ALL, "name": ALL}, "data"),
        prevent_initial_call=True,
    )
    def pin(_cur: Any, _pub: Any, gains: list[Any]) -> Any:
        if ctx.triggered_id == "pin-published":
            return None
        controller, values = _values_from(ctx.states_list[0])
        if controller is None:
            raise PreventUpdate
        return {"controller": controller, "values": values}

    # ------------------------------------------------------------ the redraw
    @app.callback(
        Output("response", "figure"), Output("metrics", "children"), Output("stability", "children"),
        Output({"type": "field-error", "key": ALL}, "children"), Output("choice-error", "children"),
        Output("timing", "children"),
        gain_values, field_values, *choice_inputs, Input("pinned", "data"), Input("show-pinned", "value"),
        State({"type": "field-error", "key": ALL}, "children"),
    )
    def redraw(_gains: Any, _fields: Any, *rest: Any) -> tuple[Any, ...]:
        t0 = time.perf_counter()
        error_keys = [item["id"]["key"] for item in ctx.outputs_list[3]]
        if not ctx.inputs_list[0]:
            raise PreventUpdate
        try:
            choices, pinned_data, show, shown = list(rest[:4]), rest[4], rest[5], list(rest[6] or [])
            form = read_form(ctx.inputs_list[0], ctx.inputs_list[1], choices)
            # only the messages that change are sent (each one is a component update in the page)
            shown += [None] * (len(error_keys) - len(shown))
            errs = [no_update if (shown[i] or "") == form.errors.get(k, "") else form.errors.get(k, "")
                    for i, k in enumerate(error_keys)]
            choice_err = " ".join(form.errors.get(k, "") for k in bench.CHOICES)
            if form.settings is None:
                return no_update, no_update, no_update, errs, choice_err, "fix the marked entries to redraw"
            s = form.settings
            run = bench.run_bench(s)
            pinned = None
            label = ""
            if show and "on" in show:
                if isinstance(pinned_data, dict) and pinned_data.get("controller") in bench_controllers():
                    pc = str(pinned_data["controller"])
                    pcontrols = b.controls(pc)
                    pv = {p.name: p.parse(pinned_data.get("values", {}).get(p.name)) for p in pcontrols.parameters}
                    label = f"pinned {pc}"
                else:
                    pc = s.controller
                    pcontrols = b.controls(pc)
                    pv = pcontrols.defaults()
                    label = f"{pcontrols.defaults_label} ({pc})"
                pinned = bench.run_bench(s.replace_values(pc, pv))
            fig = response_figure(run.trajectory, pinned.trajectory if pinned else None, label)
            server_ms = (time.perf_counter() - t0) * 1e3
            timing = f"simulated and analysed in {run.elapsed_s * 1e3:.1f} ms (page data in {server_ms:.1f} ms)"
            return (fig, _metrics_table(run, pinned, label), _stability_badge(run.stability), errs, choice_err,
                    html.Span(timing, **_data(server_ms=f"{server_ms:.3f}")))
        except FlexjointError as exc:
            return (no_update, no_update, no_update, [""] * len(error_keys), " ".join(str(exc).split()), "")
        except Exception:
            return (no_update, no_update, no_update, [""] * len(error_keys), _log_unexpected("the redraw"), "")

    # ------------------------------------------------------------ certificate
    if bench.certificate_available():
        @app.callback(Output("certificate", "children"), Input("certify", "n_clicks"), *form_states(),
                      prevent_initial_call=True)
        def certify(_n: Any, *_states: Any) -> Any:
            try:
                form = read_form(ctx.states_list[0], ctx.states_list[1], list(_states[2:6]))
                if form.settings is None:
                    return html.Span("fix the marked entries first", className="fj-error")
                v = bench.certificate_verdict(form.settings)
                return _badge(v.status, v.status.upper(), v.text, "certificate-badge")
            except FlexjointError as exc:
                return html.Span(" ".join(str(exc).split()), className="fj-error")
            except Exception:
                return html.Span(_log_unexpected("the certificate"), className="fj-error")

    # ------------------------------------------------------------ tune
    @app.callback(
        Output("tune-status", "children"), Output("tune-progress", "value"), Output("tune-progress", "max"),
        Output("tune-count", "children"), Output("tune-curve", "figure"), Output("tune-poll", "disabled"),
        Output("tune-command", "children"), Output("tune-apply", "disabled"),
        Input("tune-start", "n_clicks"), Input("tune-cancel", "n_clicks"), Input("tune-poll", "n_intervals"),
        State("tune-budget", "value"), State("tune-seed", "value"), State("tune-study", "value"),
        *form_states(),
        prevent_initial_call=True,
    )
    def tune(_start: Any, _cancel: Any, _tick: Any, budget: Any, seed: Any, study: Any, *_form: Any) -> tuple[Any, ...]:
        trig = ctx.triggered_id
        message = ""
        try:
            if trig == "tune-start":
                form = read_form(ctx.states_list[3], ctx.states_list[4], list(_form[2:6]))
                s = form.settings
                if s is None:
                    raise ConfigError("fix the marked entries first")
                controls = b.controls(s.controller)
                if not controls.tunable:
                    raise ConfigError(f"{s.controller} has no tuning space: {controls.note}")
                n = bench.parse_integer("budget", budget, lower=1, upper=5000)
                sd = bench.parse_integer("study seed", seed)
                folder = b.folder_ready()
                from ..tuning import DEFAULT_TUNER

                if isinstance(study, str) and study.strip():
                    name = bench.file_name(study, ".db", "study")
                else:
                    name = bench.free_name(folder, f"{s.controller}-{DEFAULT_TUNER}-seed{sd}", ".db",
                                           _STUDY_COMPANIONS)
                plant = b.plant_source if b.plant_source == "paper" else str(Path(b.plant_source).resolve())
                req = TuneRequest(s.controller, folder / name, n, sd, s.reference, s.disturbance, plant)
                b.job.start(req)
                left_out = []
                if s.config.integrator != "euler" or s.config.duration != 10.0:
                    left_out.append("flexjoint tune simulates 10 s with Euler")
                if not s.scenario.is_ideal:
                    left_out.append("on the ideal machine (the effects set here are not in the study)")
                message = ("note: " + ", ".join(left_out)) if left_out else ""
            elif trig == "tune-cancel":
                b.job.cancel()
        except FlexjointError as exc:
            message = " ".join(str(exc).split())
        except Exception:
            message = _log_unexpected("the tuner")
        p = b.job.progress()
        status = p.message if not message else (f"{p.message} — {message}" if p.active else message)
        count = f"{p.episodes}/{p.budget}" if p.budget else ""
        best = f"; best J so far {p.best_cost:.6g} rad" if math.isfinite(p.best_cost) else ""
        return (html.Span(status + (best if p.state != "idle" else ""), **_data(state=p.state)),
                str(p.episodes), str(max(p.budget, 1)), count, best_so_far_figure(p.best_so_far, max(p.budget, 1)),
                not p.active, p.command, not bool(p.best_params))

    # ------------------------------------------------------------ export
    @app.callback(
        Output("export-status", "children"), Input("export", "n_clicks"),
        State("export-name", "value"), State("export-overwrite", "value"),
        State({"type": "gain-value", "controller": ALL, "name": ALL}, "data"),
        prevent_initial_call=True,
    )
    def export(_n: Any, name: Any, overwrite: Any, _gains: Any) -> Any:
        try:
            controller, raw = _values_from(ctx.states_list[2])
            if controller is None:
                raise ConfigError("no controller on the bench")
            controls = b.controls(controller)
            values = {p.name: p.parse(raw.get(p.name)) for p in controls.parameters}
            text = bench.gains_toml(controller, values)
            fname = bench.file_name(name if isinstance(name, str) and name.strip() else f"gains-{controller}",
                                    ".toml", "gains file")
            path = bench.write_new_file(b.folder_ready(), fname, text, overwrite=bool(overwrite))
            return html.Span([f"wrote {path}; use it with ",
                              html.Code(f"flexjoint simulate --controller {controller} --gains {path}")],
                             **_data(path=str(path), state="written"))
        except FlexjointError as exc:
            return html.Span(" ".join(str(exc).split()), className="fj-error", **_data(state="refused"))
        except Exception:
            return html.Span(_log_unexpected("the export"), className="fj-error", **_data(state="refused"))
