"""Live numbers (step, distance to goal, SR / SPL over the episodes run so far, Hz per module) and a plot over time
(distance to goal and pose errors) drawn with plotly."""

import math
from dataclasses import dataclass

import plotly.graph_objects as go
import viser

from rnr_viz.viewer.records import StepRecord
from rnr_viz.viewer.session import EpisodeSummary


@dataclass
class StatsPanel:
    """Handles of the statistics panel."""

    numbers: viser.GuiMarkdownHandle
    plot: viser.GuiPlotlyHandle
    figure: go.Figure
    """The one figure, built once (plotly's layout validation is slow); only its traces' data change."""

    def show_numbers(self, rec: StepRecord, summary: EpisodeSummary, hz: dict[str, float], done: bool,
                     agent: str) -> None:
        self.numbers.content = numbers_markdown(rec, summary, hz, done, agent)

    def show_plot(self, records: list[StepRecord]) -> None:
        for trace, ys in zip(self.figure.data, plot_series(records)):
            trace.x, trace.y = [r.step for r in records], ys
        self.plot.figure = self.figure


def _fmt(v: float, unit: str = "", pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{100 * v:.0f} %" if pct else f"{v:.2f}{unit}"


LOOP_PARTS: tuple[str, ...] = ("agent", "sim", "map", "pca")
"""Parts of the viewer's tick (the rest of the rates are the agent's own modules, inside "agent")."""


def _rate(hz: float) -> str:
    return ">1k" if hz >= 1000 else f"{hz:.0f}"


def rates_markdown(hz: dict[str, float]) -> str:
    """``loop X Hz`` plus the tick's parts and the agent's modules, each in Hz (EMA over the steps they ran)."""
    rates = {k.removesuffix("_ms"): v for k, v in hz.items() if k != "step_ms"}
    loop = " · ".join(f"{k} {_rate(rates[k])}" for k in LOOP_PARTS if k in rates)
    modules = " · ".join(f"{k} {_rate(v)}" for k, v in sorted(rates.items()) if k not in LOOP_PARTS)
    text = f"loop **{hz.get('step_ms', math.nan):.1f} Hz** ({loop})"
    return text + (f"  \nagent modules (Hz): {modules}" if modules else "")


def numbers_markdown(rec: StepRecord, summary: EpisodeSummary, hz: dict[str, float], done: bool, agent: str) -> str:
    """The live numbers as markdown lines."""
    m = rec.measures
    err_odo = math.dist(rec.odom_pose.xz, rec.gt_pose.xz)
    err_est = math.dist(rec.est_pose.xz, rec.gt_pose.xz) if rec.est_pose is not None else math.nan
    state = "done" if done else "running"
    stop = "" if rec.stop_prob is None else f" | stop p {rec.stop_prob:.2f}"
    status = "" if rec.agent_status is None else f"  \nagent: {rec.agent_status}"
    return (
        f"**{agent}** · step **{rec.step}** ({state}){stop}{status}  \n"
        f"distance to goal **{_fmt(m.get('distance_to_goal', math.nan), ' m')}** · "
        f"odometry drift {_fmt(err_odo, ' m')} · tracking error {_fmt(err_est, ' m')}  \n"
        f"episodes {len(summary.rows)} · SR {_fmt(summary.mean('success_nrns'), pct=True)} · "
        f"SPL {_fmt(summary.mean('spl_nrns'), pct=True)}  \n"
        + rates_markdown(hz)
    )


def plot_series(records: list[StepRecord]) -> tuple[list, list, list]:
    """Distance to goal, odometry drift and tracking error (m, None where unknown) per record."""
    dist = [r.measures.get("distance_to_goal", math.nan) for r in records]
    drift = [math.dist(r.odom_pose.xz, r.gt_pose.xz) for r in records]
    est = [math.dist(r.est_pose.xz, r.gt_pose.xz) if r.est_pose is not None else None for r in records]
    return dist, drift, est


def time_plot(records: list[StepRecord]) -> go.Figure:
    """Distance to goal, odometry drift and tracking error (m) over the steps."""
    steps = [r.step for r in records]
    dist, drift, est = plot_series(records)
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=steps, y=dist, name="distance to goal", line={"color": "#f0c020"}))
    fig.add_trace(go.Scatter(x=steps, y=drift, name="odometry drift", line={"color": "#f0a028", "dash": "dot"}))
    fig.add_trace(go.Scatter(x=steps, y=est, name="tracking error", line={"color": "#3c8cff"}))
    axis = {"gridcolor": "#3a3f4b", "zerolinecolor": "#3a3f4b", "color": "#c8ccd4"}
    fig.update_layout(margin={"l": 36, "r": 8, "t": 8, "b": 30}, height=210, font={"color": "#c8ccd4", "size": 11},
                      legend={"orientation": "h", "y": -0.3}, xaxis={**axis, "title": "step"},
                      yaxis={**axis, "title": "m"}, paper_bgcolor="rgba(0,0,0,0)", plot_bgcolor="rgba(0,0,0,0)")
    return fig


def build_stats_panel(server: viser.ViserServer) -> StatsPanel:
    """Add the numbers and the plot to the current GUI container."""
    numbers = server.gui.add_markdown("")
    figure = time_plot([])
    plot = server.gui.add_plotly(figure, aspect=1.6, config={"displayModeBar": False})
    return StatsPanel(numbers, plot, figure)
