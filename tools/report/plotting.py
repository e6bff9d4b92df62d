"""Plots of one run (PNG, Agg backend): the one plotting module of the project.

Two layers:

- ``draw_*(ax, record, ...)`` draw one quantity of a
:class:`tools.simulation.inprocess.TrajectoryRecord` onto a
  given Matplotlib axes, so that figures comparing runs (``tools.report.figures``) compose them;
- ``plot_*(record, path)`` write one standard figure of one run to a PNG and return the path;
  :func:`plot_compare` puts flights side by side (``tools.replay --compare``) and
  :func:`plot_campaign` draws the per-run outcomes of a campaign (``tools.campaign``).

Everything is in the law's ENU frame (x east, y north, z up), metres, seconds and degrees.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from tools.report import metrics

if TYPE_CHECKING:
    from tools.simulation.inprocess import TrajectoryRecord

FOLLOWER_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
LEADER_COLOR = "black"
OBSTACLE_COLOR = "0.55"


def follower_color(n: int) -> str:
    """Colour of follower n, the same in every figure."""
    return FOLLOWER_COLORS[n % len(FOLLOWER_COLORS)]


def save(fig: Figure, path: str | Path) -> Path:
    """Write a figure to PNG and release it."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def draw_obstacles_plan(ax: Axes, record: TrajectoryRecord, influence: bool = True) -> None:
    """Solid cylinders (filled discs) and, optionally, influence regions (dashed) in plan view."""
    for c, r, axes_m in zip(
        record.obstacle_center_m, record.obstacle_radius_m, record.obstacle_semi_axes_m, strict=True
    ):
        ax.add_patch(plt.Circle((c[0], c[1]), r, color=OBSTACLE_COLOR, alpha=0.8, zorder=1))
        if influence:
            ax.add_patch(
                plt.Circle(
                    (c[0], c[1]), axes_m[0], fill=False, ls="--", color=OBSTACLE_COLOR, zorder=1
                )
            )


def draw_plan(
    ax: Axes,
    record: TrajectoryRecord,
    label: str = "",
    leader: bool = True,
    style: str = "-",
    color: str | None = None,
) -> None:
    """Plan view (x east, y north) of the followers' and the leader's tracks."""
    for n, name in enumerate(_run_labels(record, label)):
        ax.plot(
            record.pos_m[:, n, 0],
            record.pos_m[:, n, 1],
            style,
            color=color or follower_color(n),
            lw=1.4,
            label=name,
        )
        ax.plot(record.pos_m[0, n, 0], record.pos_m[0, n, 1], "o", color=color or follower_color(n))
    if leader:
        _draw_leader(ax, record, label, dims=2)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def _draw_leader(ax: Any, record: TrajectoryRecord, label: str, dims: int) -> None:
    """The virtual leader's track, dotted: in plan (``dims`` 2: east, north) or in 3-D (3)."""
    ax.plot(
        *record.leader_pos_m[:, :dims].T,
        ":",
        color=LEADER_COLOR,
        lw=1.0,
        label=f"{label} virtual leader".strip(),
    )


def _cylinder_surface(
    center: np.ndarray, radius: float, half_height: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mesh of a vertical cylinder's side for ``plot_surface``."""
    theta = np.linspace(0.0, 2.0 * math.pi, 40)
    z = np.array([center[2] - half_height, center[2] + half_height])
    th, zz = np.meshgrid(theta, z)
    return center[0] + radius * np.cos(th), center[1] + radius * np.sin(th), zz


def draw_3d(ax: Any, record: TrajectoryRecord, label: str = "", leader: bool = True) -> None:
    """3-D tracks with the solid cylinders drawn as surfaces (``ax`` is a 3-D axes)."""
    for c, r, h in zip(
        record.obstacle_center_m,
        record.obstacle_radius_m,
        record.obstacle_half_height_m,
        strict=True,
    ):
        ax.plot_surface(*_cylinder_surface(c, float(r), float(h)), color=OBSTACLE_COLOR, alpha=0.45)
    for n in range(record.n_followers):
        ax.plot(
            record.pos_m[:, n, 0],
            record.pos_m[:, n, 1],
            record.pos_m[:, n, 2],
            color=follower_color(n),
            lw=1.3,
            label=f"{label} UAV {n + 1}".strip(),
        )
        ax.scatter(*record.pos_m[0, n], color=follower_color(n), s=15)
    if leader:
        _draw_leader(ax, record, label, dims=3)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")


def _time_axes(ax: Axes, ylabel: str, **ylabel_style: Any) -> None:
    """Label a time-series axes (time on x, ``ylabel`` on y) and draw its grid."""
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel, **ylabel_style)
    ax.grid(True, alpha=0.3)


def _per_follower(
    ax: Axes, t: np.ndarray, values: np.ndarray, labels: list[str], style: str = "-"
) -> None:
    """One line per follower (column of ``values``) in its colour, labelled ``labels[n]``."""
    for n, name in enumerate(labels):
        ax.plot(t, values[:, n], style, color=follower_color(n), label=name)


def _uav_labels(record: TrajectoryRecord, text: str = "") -> list[str]:
    """``"UAV 1"``, ``"UAV 2"``, … each followed by ``text``."""
    return [f"UAV {n + 1}{text}" for n in range(record.n_followers)]


def _run_labels(record: TrajectoryRecord, label: str) -> list[str]:
    """Legend names of a run's followers: ``"<label> UAV n"``; a lone follower is the run
    itself (``label``, or ``"UAV"`` without one)."""
    if record.n_followers > 1:
        return [f"{label} {name}".strip() for name in _uav_labels(record)]
    return [label or "UAV"]


def _limit_line(ax: Axes, value: float, label: str | None) -> None:
    """An envelope limit: a thin dashed red horizontal line."""
    ax.axhline(value, color="red", ls="--", lw=0.8, label=label)


def draw_formation_error(ax: Axes, record: TrajectoryRecord, label: str = "") -> None:
    """Formation radius error e_R [m] (left axis) and side spread e_S [%] (right axis)."""
    t = record.time_s
    ax.plot(t, metrics.radius_error_m(record), color="tab:blue", label=f"{label} e_R".strip())
    _time_axes(ax, "radius error e_R [m]", color="tab:blue")
    twin = ax.twinx()
    spread_pct = 100.0 * metrics.side_spread(record)
    twin.plot(t, spread_pct, color="tab:red", lw=1.0)
    # Keep a fixed floor of 0 and at least 5 % of range, so round-off never looks like a signal.
    twin.set_ylim(0.0, max(5.0, 1.1 * float(np.max(spread_pct, initial=0.0))))
    twin.set_ylabel("side spread e_S [%]", color="tab:red")
    _shade_influence(ax, record)


def _shade_influence(ax: Axes, record: TrajectoryRecord) -> None:
    """Shade the time spans during which any follower is inside an influence region."""
    inside = np.any(metrics.inside_influence(record), axis=1)
    if not inside.any():
        return
    t = record.time_s
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
    for k, (start, stop) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(
            t[start],
            t[min(stop, t.size - 1)],
            color="0.85",
            zorder=0,
            label="inside an influence region" if k == 0 else None,
        )


def draw_distances(ax: Axes, record: TrajectoryRecord) -> None:
    """Pairwise follower distances and each follower's clearance to the solid obstacles."""
    t = record.time_s
    pairs = metrics.pairwise_distances_m(record)
    i, j = np.triu_indices(record.n_followers, k=1)
    for col, (a, b) in enumerate(zip(i, j, strict=True)):
        ax.plot(t, pairs[:, col], lw=1.2, label=f"UAV {a + 1}–{b + 1} distance")
    if record.obstacle_radius_m.size:
        clearance = metrics.obstacle_distances_m(record).min(axis=2)
        _per_follower(ax, t, clearance, _uav_labels(record, " clearance to obstacle"), "--")
    _time_axes(ax, "distance [m]")


def draw_heading(ax: Axes, record: TrajectoryRecord, label: str = "", style: str = "-") -> None:
    """Heading ψ of each follower [deg], ENU (from east, counter-clockwise), unwrapped."""
    heading = np.degrees(np.unwrap(record.heading_rad, axis=0))
    _per_follower(ax, record.time_s, heading, _run_labels(record, label), style)
    _time_axes(ax, "heading ψ [deg] (from east, CCW)")


def draw_bank(ax: Axes, record: TrajectoryRecord) -> None:
    """Bank of each follower [deg] (positive = left turn) with the envelope limit."""
    _per_follower(ax, record.time_s, np.degrees(record.bank_rad), _uav_labels(record))
    if math.isfinite(record.bank_max_rad):
        _limit_line(ax, math.degrees(record.bank_max_rad), "bank limit")
        _limit_line(ax, -math.degrees(record.bank_max_rad), None)
    _time_axes(ax, "bank φ [deg] (+ = left)")


def draw_airspeed(ax: Axes, record: TrajectoryRecord) -> None:
    """Airspeed of each follower [m/s] with the minimum of the envelope."""
    _per_follower(ax, record.time_s, record.airspeed_m_s, _uav_labels(record))
    if record.airspeed_min_m_s > 0.0:
        _limit_line(ax, record.airspeed_min_m_s, "V_min")
    _time_axes(ax, "airspeed V [m/s]")


def plot_plan_view(record: TrajectoryRecord, path: str | Path, title: str = "") -> Path:
    """Plan view of the tracks with the obstacles (solid and influence region)."""
    fig, ax = plt.subplots(figsize=(8, 6))
    draw_obstacles_plan(ax, record)
    draw_plan(ax, record)
    ax.set_title(title or "Plan view")
    ax.legend(fontsize=8, loc="best")
    return save(fig, path)


def plot_3d(record: TrajectoryRecord, path: str | Path, title: str = "") -> Path:
    """3-D view of the tracks with the cylinders drawn."""
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    draw_3d(ax, record)
    ax.set_title(title or "Trajectories (3-D)")
    ax.legend(fontsize=8, loc="upper left")
    return save(fig, path)


def plot_formation_error(record: TrajectoryRecord, path: str | Path, title: str = "") -> Path:
    """Formation radius error and side spread against time."""
    fig, ax = plt.subplots(figsize=(8, 4))
    draw_formation_error(ax, record)
    ax.set_title(title or f"Formation error (R* = {record.formation_radius_m:.1f} m)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return save(fig, path)


def _time_plot(
    draw: Callable[[Axes, TrajectoryRecord], None],
    record: TrajectoryRecord,
    path: str | Path,
    title: str,
    height_in: float,
) -> Path:
    """One time-series axes drawn by ``draw``, titled and saved."""
    fig, ax = plt.subplots(figsize=(8, height_in))
    draw(ax, record)
    ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return save(fig, path)


def plot_distances(record: TrajectoryRecord, path: str | Path, title: str = "") -> Path:
    """Pairwise distances and obstacle clearances against time."""
    return _time_plot(
        draw_distances,
        record,
        path,
        title or "Distances between UAVs and to the obstacle surface",
        4,
    )


def plot_heading_bank(record: TrajectoryRecord, path: str | Path, title: str = "") -> Path:
    """Heading (top) and bank (bottom) against time."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    draw_heading(top, record)
    draw_bank(bottom, record)
    top.set_title(title or "Heading and bank")
    top.set_xlabel("")
    top.legend(fontsize=8, loc="best")
    bottom.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return save(fig, path)


def plot_airspeed(record: TrajectoryRecord, path: str | Path, title: str = "") -> Path:
    """Airspeed against time."""
    return _time_plot(draw_airspeed, record, path, title or "Airspeed", 3.5)


def plot_compare(runs: Sequence[tuple[str, TrajectoryRecord]], path: str | Path) -> Path:
    """Flights side by side: one column per run, its plan view above its distances."""
    fig, axes = plt.subplots(2, len(runs), figsize=(6.5 * len(runs), 9), squeeze=False)
    for col, (name, record) in enumerate(runs):
        plan, dist = axes[0, col], axes[1, col]
        draw_obstacles_plan(plan, record)
        draw_plan(plan, record)
        plan.set_title(f"{name}: plan view")
        plan.legend(fontsize=7, loc="best")
        draw_distances(dist, record)
        dist.set_title(f"{name}: distances")
        dist.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save(fig, path)


def plot_all(record: TrajectoryRecord, directory: str | Path, stem: str) -> list[Path]:
    """Every standard plot of a run into ``directory`` as ``<stem>_<kind>.png``."""
    d = Path(directory)
    return [
        plot_3d(record, d / f"{stem}_3d.png"),
        plot_plan_view(record, d / f"{stem}_plan.png"),
        plot_formation_error(record, d / f"{stem}_formation_error.png"),
        plot_distances(record, d / f"{stem}_distances.png"),
        plot_heading_bank(record, d / f"{stem}_heading_bank.png"),
        plot_airspeed(record, d / f"{stem}_airspeed.png"),
    ]


CAMPAIGN_PANELS = (
    ("collisions", "collision events", None),
    ("min_clearance_m", "min clearance to obstacles [m]", 10.0),
    ("min_separation_m", "min follower separation [m]", 15.0),
    ("time_to_goal_s", "time to goal [s] (reached only)", None),
    ("formation_rms_m", "formation RMS e_R [m]", None),
)
"""Per-run quantities of the campaign figure: key, axis label, criterion line (or None)."""


def plot_campaign(
    runs: Sequence[Mapping[str, Any]], modes: Sequence[str], path: str | Path, title: str = ""
) -> Path:
    """The campaign figure: success rate per mode, then every run's value of each
    :data:`CAMPAIGN_PANELS` quantity by mode (spread sideways), the median as a bar.

    ``runs`` hold ``mode``, ``success`` and the panels' keys (numbers, or their text as in the
    campaign's CSV; inf times are left out of their panel).
    """
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5))
    flat = axes.ravel()
    by_mode = {m: [r for r in runs if r["mode"] == m] for m in modes}
    x = np.arange(len(modes))
    rates = [
        100.0 * np.mean([str(r["success"]).lower() == "true" for r in rs]) if rs else 0.0
        for rs in by_mode.values()
    ]
    bars = flat[0].bar(x, rates, color="tab:green", width=0.5)
    flat[0].bar_label(bars, labels=[f"{v:.0f} %" for v in rates])
    flat[0].set_ylim(0, 100)
    flat[0].set_ylabel("success [%]")
    for ax, (key, label, line) in zip(flat[1:], CAMPAIGN_PANELS, strict=True):
        for i, rs in enumerate(by_mode.values()):
            values = np.array([float(r[key]) for r in rs])
            values = values[np.isfinite(values)]
            if values.size == 0:
                continue
            spread = np.linspace(-0.2, 0.2, values.size) if values.size > 1 else np.zeros(1)
            ax.plot(i + spread, values, "o", ms=3.5, alpha=0.6, color=follower_color(i))
            ax.hlines(np.median(values), i - 0.3, i + 0.3, colors="black", lw=2)
        if line is not None:
            ax.axhline(line, color="tab:red", ls="--", lw=1)
        ax.set_ylabel(label)
    for ax in flat:
        ax.set_xticks(x, modes)
        ax.set_xlim(-0.6, len(modes) - 0.4)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)
