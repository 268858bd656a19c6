"""Live numbers (step, distance to goal, SR / SPL over the episodes run so far, Hz per module) and a plot over time
(distance to goal and pose errors) drawn with viser's uPlot chart.

uPlot rather than plotly: the page has to load plotly.js (megabytes) before it draws anything else, which delayed the
scene by 2.2 s in headless Chromium (4.8 -> 2.6 s from connecting to the mesh drawn, measured with and without the
plot), and each plotly update re-lays out the figure; a uPlot update only sends the arrays."""

import math
from dataclasses import dataclass

import numpy as np
import viser

from rnr_viz.viewer.records import StepRecord
from rnr_viz.viewer.session import EpisodeSummary


@dataclass
class StatsPanel:
    """Handles of the statistics panel."""

    numbers: viser.GuiMarkdownHandle
    plot: viser.GuiUplotHandle

    def show_numbers(self, rec: StepRecord, summary: EpisodeSummary, hz: dict[str, float], done: bool,
                     agent: str) -> None:
        self.numbers.content = numbers_markdown(rec, summary, hz, done, agent)

    def show_plot(self, records: list[StepRecord]) -> None:
        self.plot.data = plot_data(records)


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


def plot_data(records: list[StepRecord]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The chart's arrays: step, distance to goal, odometry drift, tracking error (NaN where unknown: not drawn)."""
    dist, drift, est = plot_series(records)
    steps = np.array([r.step for r in records], np.float64)
    return steps, _nan_array(dist), _nan_array(drift), _nan_array(est)


def _nan_array(values: list) -> np.ndarray:
    """float64 array of ``values`` with None as NaN."""
    return np.array([math.nan if v is None else v for v in values], np.float64)


TEXT_COLOR, GRID_COLOR = "#c8ccd4", "#3a3f4b"
SERIES: tuple[tuple[str, str, list[int] | None], ...] = (
    ("distance to goal (m)", "#f0c020", None),
    ("odometry drift (m)", "#f0a028", [4, 4]),
    ("tracking error (m)", "#3c8cff", None),
)
"""Label, colour and dash of each plotted series."""


def build_stats_panel(server: viser.ViserServer) -> StatsPanel:
    """Add the numbers and the plot to the current GUI container."""
    numbers = server.gui.add_markdown("")
    series = [viser.uplot.Series(label="step")]
    for label, color, dash in SERIES:
        s = viser.uplot.Series(label=label, stroke=color, width=2)
        if dash is not None:
            s["dash"] = dash
        series.append(s)
    axis = viser.uplot.Axis(stroke=TEXT_COLOR, grid={"stroke": GRID_COLOR, "width": 1},
                            ticks={"stroke": GRID_COLOR, "width": 1})
    plot = server.gui.add_uplot(
        plot_data([]), tuple(series), aspect=1.6,
        scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
        axes=(viser.uplot.Axis(**axis, label="step"), viser.uplot.Axis(**axis, label="m")),
        legend=viser.uplot.Legend(show=True, live=False),
    )
    return StatsPanel(numbers, plot)
