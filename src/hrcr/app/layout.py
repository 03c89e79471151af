"""The page: its layout (sidebar with the robot, simulation and actuation fields; the
simulation view with the 3D animation, response and tension plots; the kinematics view)
and the small component builders the callbacks share (messages, tables, sliders).

The JavaScript player and the style sheet are files in ``assets/`` (``hrcr.js``,
``style.css``) that Dash serves with the page."""

from __future__ import annotations

from pathlib import Path

from ..viz import scene as S
from .figures import response_placeholder, scene_placeholder
from .inputs import (
    ACTUATION_DEFAULTS,
    CONTROLLERS,
    GAINS,
    ROBOT_DEFAULTS,
    InputError,
    default_q,
    default_scenario,
    scenario_names,
    section_count,
)

__all__ = ["ASSETS", "INDEX", "html_table", "kinematics_sliders", "layout", "message"]

#: the folder Dash serves as the page's assets (the player script, the style sheet)
ASSETS = Path(__file__).with_name("assets")

INDEX = """<!DOCTYPE html>
<html>
  <head>
    {%metas%}
    <title>{%title%}</title>
    {%favicon%}
    {%css%}
  </head>
  <body>
    {%app_entry%}
    <footer>{%config%}{%scripts%}{%renderer%}</footer>
  </body>
</html>
"""



#: the time cursor over a time plot (a plain div moved by assets/hrcr.js)
_CURSOR = {"position": "absolute", "display": "none", "width": "0px",
           "borderLeft": "1px solid #888", "pointerEvents": "none", "top": "0px",
           "left": "0px", "height": "0px"}


def _field(label, component):
    from dash import html

    return html.Div([html.Label(label), component], className="field")


def _num(id_, value, **kw):
    from dash import dcc

    return dcc.Input(id=id_, type="number", value=value, debounce=True,
                     style={"width": "150px"}, **kw)


def layout():
    from dash import dcc, html

    names = scenario_names()
    ctrl = "smc"
    robot_card = html.Div([
        html.H3("Robot"),
        _field("sections N", _num("robot-n", ROBOT_DEFAULTS["robot-n"], step=1)),
        _field("preset", dcc.Dropdown(
            id="robot-preset", value="paper", clearable=False, style={"width": "170px"},
            options=[{"label": "paper (Table 3)", "value": "paper"},
                     {"label": "paper, consistent A_P", "value": "paper_consistent"}])),
        _field("section length [m]", _num("robot-length", ROBOT_DEFAULTS["robot-length"],
                                          step="any")),
        _field("cable distance α [m]", _num("robot-alpha", ROBOT_DEFAULTS["robot-alpha"],
                                            step="any")),
        _field("damping [N·m·s/rad]", _num("robot-damping", ROBOT_DEFAULTS["robot-damping"],
                                           step="any")),
    ], className="card")
    gain_groups = []
    for c, gs in GAINS.items():
        fields = [_field(lab, _num(f"gain-{c}-{g}", d, step="any")) for g, lab, d in gs]
        if not fields:
            fields = [html.Div("Table 2 gains (fixed)", style={"fontSize": "13px"})]
        gain_groups.append(html.Div(fields, id=f"gains-{c}",
                                    style={"display": "block" if c == ctrl else "none"}))
    sim_card = html.Div([
        html.H3("Simulation"),
        _field("scenario", dcc.Dropdown(id="scenario", options=names, value=default_scenario(),
                                        clearable=False, style={"width": "170px"})),
        _field("controller", dcc.Dropdown(
            id="controller", value=ctrl, clearable=False, style={"width": "170px"},
            options=[{"label": lab, "value": v} for v, lab in CONTROLLERS])),
        *gain_groups,
        html.Div([
            _field("actuation", dcc.RadioItems(
                id="act-mode", value=ACTUATION_DEFAULTS["act-mode"], inline=True,
                options=[{"label": " torque ", "value": "torque"},
                         {"label": " tension ", "value": "tension"}])),
            html.Div([
                _field("f_min [N]", _num("act-fmin", ACTUATION_DEFAULTS["act-fmin"], step="any")),
                _field("f_max [N] (empty: none)", _num("act-fmax", ACTUATION_DEFAULTS["act-fmax"],
                                                       step="any")),
            ], id="act-fields", style={"display": "none"}),
        ], id="act-card", style={"borderTop": "1px solid #eee", "marginTop": "6px",
                                 "paddingTop": "4px"}),
        _field("disturbance observer", dcc.Checklist(
            id="dob", value=[], options=[{"label": " DOB (10 Hz)", "value": "on"}])),
        html.Div([html.Button("Run", id="run-btn", n_clicks=0,
                              style={"fontWeight": "bold", "marginTop": "8px"})]),
    ], className="card", id="sim-card")
    sidebar = html.Div([
        dcc.RadioItems(id="mode", value="sim", inline=True,
                       options=[{"label": " Simulation ", "value": "sim"},
                                {"label": " Kinematics ", "value": "kin"}],
                       style={"marginBottom": "8px", "fontWeight": "bold"}),
        robot_card, sim_card,
    ], style={"width": "360px", "flex": "0 0 360px", "padding": "10px"})

    fig0 = scene_placeholder()
    sim_view = html.Div([
        dcc.Loading(html.Div(id="message"), type="dot"),
        dcc.Graph(id="robot-3d", figure=fig0, config={"displaylogo": False},
                  style={"height": "520px"}),
        html.Div([
            html.Button("Play", id="play-btn", n_clicks=0),
            html.Span("speed ", style={"fontSize": "13px"}),
            dcc.Dropdown(id="anim-speed", value=1, clearable=False,
                         options=[{"label": f"{v:g}×", "value": v}
                                  for v in (0.25, 0.5, 1, 2, 4)],
                         style={"width": "80px", "display": "inline-block",
                                "verticalAlign": "middle"}),
            html.Span("", id="anim-time", style={"marginLeft": "12px", "fontSize": "13px",
                                                  "fontFamily": "monospace"}),
        ], style={"display": "flex", "alignItems": "center", "gap": "6px"}),
        dcc.Slider(id="frame-slider", min=0, max=1, step=1, value=0, marks=None,
                   updatemode="drag", allow_direct_input=False),
        dcc.Interval(id="anim-interval", interval=40, disabled=True),
        dcc.Store(id="anim-store"),
        dcc.Store(id="run-id"),
        html.Div([
            html.Button("Download data (CSV)", id="dl-csv-btn", n_clicks=0),
            html.Button("Download figures (PNG, zip)", id="dl-fig-btn", n_clicks=0),
            dcc.Download(id="download-csv"), dcc.Download(id="download-figures"),
        ], style={"margin": "8px 0"}),
        html.Div(id="dl-message"),
        html.Div(id="metrics", className="card"),
        html.Div([
            dcc.Graph(id="response-graph", config={"displaylogo": False},
                      figure=response_placeholder()),
            html.Div(id="response-cursor", style=_CURSOR),
        ], style={"position": "relative"}),
        html.Div([
            html.H3("Cable tensions", style={"margin": "4px 0", "fontSize": "15px"}),
            html.Div("", id="tension-summary", style={"fontSize": "13px", "color": "#555"}),
            html.Div([
                dcc.Graph(id="tension-graph", config={"displaylogo": False}),
                html.Div(id="tension-cursor", style=_CURSOR),
            ], style={"position": "relative"}),
        ], id="tension-box", className="card", style={"display": "none"}),
    ], id="sim-view")
    kin_view = html.Div([
        html.Div([
            html.Div(id="kin-sliders", children=kinematics_sliders(2),
                     style={"width": "300px", "flex": "0 0 300px"}),
            html.Div([
                html.Div(id="kin-message"),
                html.Div("", id="kin-tip", style={"fontFamily": "monospace",
                                                  "fontSize": "14px", "margin": "4px 0"}),
                html.Div(id="kin-cables"),
                dcc.Graph(id="kin-graph", config={"displaylogo": False},
                          style={"height": "560px"}),
            ], style={"flex": "1 1 auto"}),
        ], style={"display": "flex", "gap": "12px"}),
    ], id="kin-view", style={"display": "none"})
    return html.Div([
        html.Div([html.H2("hrcr — multi-section continuum robot", style={"margin": "0"}),
                  html.Span("PCC kinematics, Euler–Lagrange dynamics, PID / FLC / SMC control",
                            style={"color": "#666", "fontSize": "13px"})],
                 style={"padding": "10px 14px", "borderBottom": "1px solid #ddd",
                        "background": "#fff"}),
        html.Div([sidebar, html.Div([sim_view, kin_view],
                                    style={"flex": "1 1 auto", "padding": "10px",
                                           "minWidth": "0"})],
                 style={"display": "flex"}),
    ])



def message(text: str, kind: str = "error"):
    from dash import html

    colours = {"error": ("#fdecea", "#a11"), "ok": ("#edf7ed", "#1e4620")}
    bg, fg = colours[kind]
    return html.Div(text, className=f"hrcr-{kind}", role="alert" if kind == "error" else None,
                    style={"background": bg, "color": fg, "padding": "6px 10px",
                           "borderRadius": "4px", "whiteSpace": "pre-wrap"})


def html_table(header, rows, table_id, caption=None):
    from dash import html

    th = {"textAlign": "left", "padding": "2px 10px", "borderBottom": "1px solid #999"}
    td = {"padding": "2px 10px", "borderBottom": "1px solid #eee"}
    children = [html.Caption(caption, style={"textAlign": "left", "color": "#555"})] \
        if caption else []
    children += [html.Thead(html.Tr([html.Th(h, style=th) for h in header])),
                 html.Tbody([html.Tr([html.Td(c, style=td) for c in r]) for r in rows])]
    return html.Table(children, id=table_id, style={"borderCollapse": "collapse",
                                                    "fontSize": "13px"})


def kinematics_sliders(n_sections):
    """Slider blocks for θ_i, φ_i of N sections (pattern-matching ids ``kin-q``)."""
    from dash import dcc, html

    try:
        n = section_count(n_sections)
    except InputError:
        from dash import no_update

        return no_update
    q0 = default_q(n)
    out = []
    for i in range(n):
        for a, (sym, lo, hi) in enumerate((("θ", 0, 180), ("φ", -180, 180))):
            j = 2 * i + a
            out.append(html.Div([
                html.Label(f"{sym}{i + 1} [deg]", style={"fontSize": "13px",
                                                          "color": S.section_color(i)}),
                dcc.Slider(id={"type": "kin-q", "index": j}, min=lo, max=hi, step=1,
                           value=q0[j], updatemode="drag", marks=None,
                           tooltip={"placement": "bottom", "always_visible": False}),
            ], className="kin-slider", style={"marginBottom": "4px"}))
    return out

