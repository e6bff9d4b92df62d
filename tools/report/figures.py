"""Regenerate the paper's Figs. 8–13 and the fixed-wing FW-1/FW-3 pictures as PNG.

Usage::

    python -m tools.report.figures [--out docs/figures]

Paper-scale figures integrate the law's own functions on point masses
(:func:`tools.simulation.inprocess.fly_single_uav`,
:func:`tools.simulation.inprocess.fly_point_mass_formation`) with the
set-ups of the paper-scale tests P3–P9 (their defaults: cylinder r = 3 m,
half-height 4 m, influence 1.5 × Eq. 21, d_s = 1 m, k_w = 4, goal attraction k_t = 1,
r_t = 5 m, |v| ≤ 10 m/s; formation gains of ``paper_scale()``). The fixed-wing pictures fly
the emulator's dynamics in process (:func:`tools.simulation.inprocess.fly_scenario`). Each figure
prints the
numbers it shows, so the reproduction table can quote them.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from companion.law import AvoidanceMode, AvoidanceParams, Obstacle, paper_scale
from tools.report import metrics, plotting
from tools.simulation import fw_scenarios as fw
from tools.simulation.inprocess import (
    TrajectoryRecord,
    fly_point_mass_formation,
    fly_scenario,
    fly_single_uav,
)

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "docs" / "figures"

R_CYL, H_CYL = 3.0, 4.0
FIG8_START = np.array([0.0, 2.0, 0.0])
FIG8_CENTRE = np.array([40.0, 10.0, 6.0])
FIG8_GOAL = 2.0 * FIG8_CENTRE - FIG8_START
_LINE = (FIG8_GOAL - FIG8_START) / np.linalg.norm(FIG8_GOAL - FIG8_START)
_LAT = np.cross([0.0, 0.0, 1.0], _LINE) / np.linalg.norm(np.cross([0.0, 0.0, 1.0], _LINE))
FIG9_FOLLOWERS = np.array([[2.0, 2.0, 6.0], [-10.0, 2.0, 7.0], [20.0, 0.0, 5.0]])
FIG9_LEADER = (20.0, 10.0, 10.0)
P9_CENTRE = np.array([60.0, -1.02, 20.0])

BASELINE_STYLE = {"color": "tab:red", "ls": "--", "lw": 1.6}
ROTATIONAL_STYLE = {"color": "tab:blue", "ls": "-", "lw": 1.6}


def fig8_avoidance(**changes: object) -> AvoidanceParams:
    """Fig. 8 avoidance parameters (the paper-scale defaults), with changes."""
    return dataclasses.replace(AvoidanceParams(eq21_scale=1.5, safety_m=1.0, k_w=4.0), **changes)


def _report(name: str, **values: float | str) -> None:
    """Print the numbers a figure shows (the CLI's output, quoted by the docs)."""
    text = ", ".join(
        f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()
    )
    print(f"{name}: {text}")


def _disc(ax: Axes, centre: Sequence[float], radius: float, influence: float, label: bool) -> None:
    """A cylinder seen from above and its influence circle."""
    ax.add_patch(
        plt.Circle(
            (centre[0], centre[1]),
            radius,
            color=plotting.OBSTACLE_COLOR,
            alpha=0.8,
            label="cylinder" if label else None,
        )
    )
    ax.add_patch(
        plt.Circle(
            (centre[0], centre[1]),
            influence,
            fill=False,
            ls=":",
            color=plotting.OBSTACLE_COLOR,
            label="influence region" if label else None,
        )
    )


def _xy(ax: Axes, rec: TrajectoryRecord, label: str, **style: object) -> None:
    ax.plot(rec.pos_m[:, 0, 0], rec.pos_m[:, 0, 1], label=label, **style)  # type: ignore[arg-type]


def _endpoints(ax: Axes, start: np.ndarray, goal: np.ndarray) -> None:
    ax.plot(*start[:2], "ko", ms=5, label="start")
    ax.plot(*goal[:2], "k*", ms=11, label="goal")


def _axes_xy(ax: Axes, title: str) -> None:
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)


def figure_8(out: Path) -> Path:
    """Fig. 8: the general APF is held on the start–obstacle–goal line; the rotational field is not.

    (a) P3 geometry (start (0,2,0), obstacle (40,10,6), goal (80,18,12)), plan view;
    (b) P3b, the true local minimum of a close pair in the plane z = 6;
    (c) speed of the UAV against time (log scale) in both cases.
    """
    obstacles = [Obstacle(FIG8_CENTRE, R_CYL, H_CYL)]
    av = fig8_avoidance()
    base = fly_single_uav(FIG8_START, FIG8_GOAL, obstacles, av, 25.0, baseline=True)
    auto = fly_single_uav(FIG8_START, FIG8_GOAL, obstacles, av, 25.0)
    ccw = fly_single_uav(
        FIG8_START, FIG8_GOAL, obstacles, fig8_avoidance(forced_mode=AvoidanceMode.CCW), 25.0
    )
    start_b = np.array([0.0, 2.0, 6.0])
    goal_b = np.array([80.0, 18.0, 6.0])
    centre_b = np.array([40.0, 10.0, 6.0])
    pair = [
        Obstacle(centre_b + 3.5 * _LAT, R_CYL, H_CYL),
        Obstacle(centre_b - 3.5 * _LAT, R_CYL, H_CYL),
    ]
    base_b = fly_single_uav(start_b, goal_b, pair, av, 45.0, baseline=True, planar=True)
    rot_b = fly_single_uav(
        start_b, goal_b, pair, fig8_avoidance(horizontal_only=True), 45.0, planar=True
    )

    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
    a, b, c = axes
    influence = float(auto.obstacle_semi_axes_m[0, 0])
    _disc(a, FIG8_CENTRE, R_CYL, influence, True)
    _xy(a, base, "general APF (held at the saddle)", **BASELINE_STYLE)
    _xy(a, auto, "rotational field, automatic choice (cw)", **ROTATIONAL_STYLE)
    _xy(a, ccw, "rotational field, forced ccw", color="tab:green", lw=1.2)
    a.plot(*base.pos_m[round(15.0 / 0.005), 0, :2], "rx", ms=9, label="general APF at t = 15 s")
    _endpoints(a, FIG8_START, FIG8_GOAL)
    _axes_xy(a, "(a) Fig. 8 set-up, plan view")
    a.legend(fontsize=7.5, loc="upper left")

    for k, o in enumerate(pair):
        _disc(b, o.center_m, R_CYL, float(rot_b.obstacle_semi_axes_m[k, 0]), k == 0)
    _xy(b, base_b, "general APF (trapped)", **BASELINE_STYLE)
    _xy(b, rot_b, "rotational field (one mode for the pair)", **ROTATIONAL_STYLE)
    b.plot(*base_b.pos_m[-1, 0, :2], "rx", ms=9, label="general APF at t = 45 s")
    _endpoints(b, start_b, goal_b)
    _axes_xy(b, "(b) close pair, plane z = 6 m: a true local minimum")
    b.legend(fontsize=7.5, loc="upper left")

    floor = 1e-14
    for rec, label, style in (
        (base, "(a) general APF: saddle, round-off then grows", BASELINE_STYLE),
        (auto, "(a) rotational, until the goal", ROTATIONAL_STYLE),
        (base_b, "(b) general APF: stays at rest", {**BASELINE_STYLE, "color": "tab:orange"}),
        (rot_b, "(b) rotational, until the goal", {**ROTATIONAL_STYLE, "color": "tab:cyan"}),
    ):
        t_goal = metrics.time_to_goal_s(rec)
        end = int(np.searchsorted(rec.time_s, t_goal)) + 1 if math.isfinite(t_goal) else None
        speed = np.maximum(np.linalg.norm(rec.vel_m_s[1:end, 0], axis=1), floor)
        c.semilogy(rec.time_s[1:end], speed, label=label, **style)  # type: ignore[arg-type]
    c.axvline(15.0, color="0.5", lw=0.8, ls=":")
    c.set_xlabel("time [s]")
    c.set_ylabel("speed |v| [m/s] (log)")
    c.set_ylim(floor, 50.0)
    c.grid(True, which="both", alpha=0.3)
    c.set_title("(c) speed: the general APF comes to rest", fontsize=10)
    c.legend(fontsize=7.5, loc="center right")
    fig.suptitle(
        "Fig. 8 — local-minimum escape: general APF vs rotational field "
        "(point mass ṗ = sat₁₀(F), cylinder r = 3 m, h/2 = 4 m)",
        fontsize=11,
    )
    fig.tight_layout()
    path = plotting.save(fig, out / "fig08_local_minimum.png")
    s_auto, s_ccw, s_rot_b = (metrics.summarize(r) for r in (auto, ccw, rot_b))
    k15 = round(15.0 / 0.005)
    _report(
        "Fig. 8",
        baseline_speed_15s=float(np.linalg.norm(base.vel_m_s[k15, 0])),
        baseline_dist_centre_15s=float(np.linalg.norm(base.pos_m[k15, 0] - FIG8_CENTRE)),
        auto_t_goal=s_auto["time_to_goal_s"],
        auto_clearance=s_auto["min_clearance_m"],
        auto_path_ratio=s_auto["path_length_ratio"],
        ccw_t_goal=s_ccw["time_to_goal_s"],
        pair_baseline_speed_end=float(np.linalg.norm(base_b.vel_m_s[-1, 0])),
        pair_baseline_goal_dist=float(np.linalg.norm(base_b.pos_m[-1, 0] - goal_b)),
        pair_rot_t_goal=s_rot_b["time_to_goal_s"],
        pair_rot_clearance=s_rot_b["min_clearance_m"],
    )
    return path


def _lateral_m(rec: TrajectoryRecord) -> tuple[np.ndarray, np.ndarray]:
    """(along-track, signed lateral offset) of the single UAV from the start–goal line."""
    rel = rec.pos_m[:, 0] - FIG8_START
    return rel @ _LINE, rel @ _LAT


def figures_10_11(out: Path) -> list[Path]:
    """Figs. 10/11: lateral error and heading, general vs rotational APF (P6 set-up).

    The obstacle is shifted sideways by 0.5 m and 1.5 m from the Fig. 8 line (so the general
    APF is not held at a saddle); rotational field restricted to the horizontal modes.
    """
    runs = {}
    for shift in (0.5, 1.5):
        obstacles = [Obstacle(FIG8_CENTRE + shift * _LAT, R_CYL, H_CYL)]
        runs[shift] = (
            fly_single_uav(FIG8_START, FIG8_GOAL, obstacles, fig8_avoidance(), 30.0, baseline=True),
            fly_single_uav(
                FIG8_START, FIG8_GOAL, obstacles, fig8_avoidance(horizontal_only=True), 30.0
            ),
        )
    fig10, axes10 = plt.subplots(1, 2, figsize=(13, 4.4), sharey=True)
    fig11, axes11 = plt.subplots(2, 2, figsize=(13, 7), sharex=True, sharey="col")
    for col, (shift, (base, rot)) in enumerate(runs.items()):
        ax = axes10[col]
        for rec, label, style in (
            (base, "general APF", BASELINE_STYLE),
            (rot, "APF with rotation vector", ROTATIONAL_STYLE),
        ):
            t_goal = metrics.time_to_goal_s(rec)
            end = np.searchsorted(rec.time_s, t_goal) + 1 if math.isfinite(t_goal) else None
            along, lateral = _lateral_m(rec)
            ax.plot(along[:end], lateral[:end], label=label, **style)  # type: ignore[arg-type]
        centre_along = float((FIG8_CENTRE - FIG8_START) @ _LINE)
        ax.axvspan(centre_along - R_CYL, centre_along + R_CYL, color="0.85", label="cylinder")
        ax.set_xlabel("distance along the start–goal line [m]")
        ax.set_title(f"obstacle shifted {shift} m off the line", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        for row, (rec, name) in enumerate(((base, "general APF"), (rot, "rotation vector"))):
            ax11 = axes11[row, col]
            heading = np.degrees(np.unwrap(rec.heading_rad[:, 0]))
            moving = (np.linalg.norm(rec.vel_m_s[:, 0], axis=1) > 0.1) & (
                rec.time_s <= metrics.time_to_goal_s(rec)
            )
            style = BASELINE_STYLE if row == 0 else ROTATIONAL_STYLE
            ax11.plot(rec.time_s[moving], heading[moving], **style)  # type: ignore[arg-type]
            ax11.set_ylabel("heading ψ [deg]")
            ax11.set_title(f"({'ab'[row]}) {name}, obstacle shifted {shift} m", fontsize=10)
            ax11.grid(True, alpha=0.3)
            if row == 1:
                ax11.set_xlabel("time [s] (until the goal is reached)")
            s = metrics.summarize(rec)
            _, lateral = _lateral_m(rec)
            reached = int(np.searchsorted(rec.time_s, s["time_to_goal_s"])) + 1
            _report(
                f"Fig. 10/11 shift {shift} m {name}",
                t_goal=s["time_to_goal_s"],
                path_m=metrics.path_length_m(rec.pos_m[:reached, 0]),
                max_lateral=float(np.abs(lateral).max()),
                heading_pp_deg=float(np.ptp(heading[moving])),
                clearance=s["min_clearance_m"],
                chatter=float(s["chatter_index"]),
            )
    axes10[0].set_ylabel("lateral distance from the start–goal line [m]")
    fig10.suptitle("Fig. 10 — lateral distance error, general vs rotational APF", fontsize=11)
    fig10.tight_layout()
    fig11.suptitle(
        "Fig. 11 — heading angle (from +x, counter-clockwise), general vs rotational APF",
        fontsize=11,
    )
    fig11.tight_layout()
    return [
        plotting.save(fig10, out / "fig10_lateral_error.png"),
        plotting.save(fig11, out / "fig11_heading.png"),
    ]


def _triangles(ax: Axes, rec: TrajectoryRecord, times_s: Sequence[float]) -> None:
    """Join the followers at the given times (shows the shape of the formation)."""
    for t in times_s:
        k = int(np.argmin(np.abs(rec.time_s - t)))
        loop = np.vstack([rec.pos_m[k], rec.pos_m[k, :1]])
        ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], color="0.4", lw=0.9)


def figure_9(out: Path) -> Path:
    """Fig. 9: assembly from the paper's loose start into the regular triangle (P8)."""
    rec = fly_point_mass_formation(FIG9_FOLLOWERS, FIG9_LEADER, [], paper_scale(), 40.0)
    fig = plt.figure(figsize=(14, 5.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    early = rec.window(0.0, 12.0)
    plotting.draw_3d(ax3, early)
    _triangles(ax3, early, (0.0, 3.0, 6.0, 12.0))
    ax3.set_title(
        "(a) first 12 s, leader under the Sec. VI force;\ngrey: the triangle at t = 0, 3, 6, 12 s",
        fontsize=9,
    )
    ax3.legend(fontsize=8, loc="upper left")
    ax = fig.add_subplot(1, 2, 2)
    plotting.draw_formation_error(ax, rec)
    ax.set_title(f"(b) formation error (R* = {rec.formation_radius_m:.2f} m)", fontsize=10)
    fig.suptitle("Fig. 9 — from loose to close formation (paper scale, point masses)", fontsize=11)
    fig.tight_layout()
    path = plotting.save(fig, out / "fig09_assembly.png")
    s = metrics.summarize(rec)
    sides = metrics.pairwise_distances_m(rec)[-1]
    _report(
        "Fig. 9",
        r_star=rec.formation_radius_m,
        settle_5pct=s["settle_time_s"],
        min_pair=s["min_pairwise_m"],
        side_min=float(sides.min()),
        side_max=float(sides.max()),
    )
    return path


def figures_12_13(out: Path) -> list[Path]:
    """Figs. 12/13: the formation tracks the moving target past a cylinder (P9)."""
    obstacle = Obstacle(P9_CENTRE, R_CYL, H_CYL)
    full = fly_point_mass_formation(FIG9_FOLLOWERS, FIG9_LEADER, [obstacle], paper_scale(), 30.0)
    # Show the stretch the paper shows: until the leader is 60 m past the obstacle.
    t_end = float(full.time_s[np.argmax(full.leader_pos_m[:, 0] > P9_CENTRE[0] + 60.0)])
    rec = full.window(0.0, t_end)
    fig = plt.figure(figsize=(14, 5.8))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    plotting.draw_3d(ax3, rec)
    ax3.set_title("(a) 3-D", fontsize=10)
    ax3.legend(fontsize=8, loc="upper left")
    ax = fig.add_subplot(1, 2, 2)
    plotting.draw_obstacles_plan(ax, rec)
    plotting.draw_plan(ax, rec)
    ax.set_title("(b) plan view (dashed: influence region of the cylinder)", fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    fig.suptitle("Fig. 12 — formation tracking the moving target past the cylinder", fontsize=11)
    fig.tight_layout()
    p12 = plotting.save(fig, out / "fig12_tracking.png")

    fig, ax = plt.subplots(figsize=(10, 4.5))
    along = rec.leader_pos_m[:, 0]
    clearance = metrics.obstacle_distances_m(rec)[:, :, 0]
    centre_dist = np.linalg.norm(rec.pos_m - P9_CENTRE, axis=2)
    for n in range(rec.n_followers):
        color = plotting.follower_color(n)
        ax.plot(along, clearance[:, n], color=color, label=f"UAV {n + 1}: to the surface")
        ax.plot(along, centre_dist[:, n], color=color, ls=":", label=f"UAV {n + 1}: to the centre")
    ax.axhline(1.0, color="red", ls="--", lw=0.8, label="safety distance d_s = 1 m")
    ax.set_xlabel("virtual leader x (along track) [m]")
    ax.set_ylabel("distance UAV–obstacle [m]")
    ax.set_ylim(0.0, 25.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("Fig. 13 — distance between each UAV and the obstacle", fontsize=11)
    fig.tight_layout()
    p13 = plotting.save(fig, out / "fig13_obstacle_distance.png")
    s = metrics.summarize(full)
    modes = sorted({int(m) for m in np.unique(full.mode)} - {0})
    _report(
        "Fig. 12/13",
        clearances=" / ".join(
            f"{c:.2f}" for c in metrics.obstacle_distances_m(full).min(axis=(0, 2))
        ),
        min_pair=s["min_pairwise_m"],
        modes=",".join(AvoidanceMode(m).name.lower() for m in modes),
        reformation=s["reformation_time_s"],
    )
    return [p12, p13]


def _fw_report(name: str, rec: TrajectoryRecord, scenario: fw.FwScenario) -> None:
    s = metrics.summarize(rec, settle_after_s=scenario.criteria.formation_rms_after_s)
    _report(
        name,
        settle=s["settle_time_s"],
        min_pair=s["min_pairwise_m"],
        clearance=s["min_clearance_m"],
        e_r_max=s["radius_error_max_m"],
        reformation=s["reformation_time_s"],
        bank_max=s["bank_abs_max_deg"],
        v_min=s["airspeed_min_m_s"],
        v_max=s["airspeed_max_m_s"],
        failed="; ".join(metrics.failed_criteria(s, scenario.criteria)) or "none",
    )


def figure_fw1(out: Path) -> Path:
    """FW-1: assembly of three fixed wings from the Fig. 9 start scaled ×10."""
    sc = fw.fw1()
    rec = fly_scenario(sc)
    fig = plt.figure(figsize=(15, 5.5))
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    plotting.draw_3d(ax3, rec)
    ax3.set_title("(a) 3-D tracks", fontsize=10)
    ax3.legend(fontsize=7, loc="upper left")
    ax = fig.add_subplot(1, 3, 2)
    plotting.draw_formation_error(ax, rec)
    ax.set_title(f"(b) formation error (R* = {rec.formation_radius_m:.1f} m)", fontsize=10)
    ax = fig.add_subplot(1, 3, 3)
    plotting.draw_airspeed(ax, rec)
    ax.set_title("(c) airspeed", fontsize=10)
    ax.legend(fontsize=8)
    fig.suptitle(
        "FW-1 — fixed-wing assembly (emulator dynamics, roll/pitch lags 0.15/0.20 s, 50 Hz law)",
        fontsize=11,
    )
    fig.tight_layout()
    _fw_report("FW-1", rec, sc)
    return plotting.save(fig, out / "fw1_assembly.png")


def figure_fw3(out: Path) -> Path:
    """FW-3: head-on tower, (a) individual avoidance, (b) formation-level avoidance."""
    fig, axes = plt.subplots(2, 2, figsize=(15, 9))
    for col, formation_level in enumerate((False, True)):
        sc = fw.fw3(formation_level)
        rec = fly_scenario(sc)
        ax = axes[0, col]
        x = rec.leader_pos_m[:, 0]
        near = rec.window(
            float(rec.time_s[np.argmax(x > 300.0)]), float(rec.time_s[np.argmax(x > 1200.0)])
        )
        plotting.draw_obstacles_plan(ax, near)
        plotting.draw_plan(ax, near)
        title = (
            "leader flies through, followers avoid"
            if col == 0
            else "leader avoids R*-inflated tower"
        )
        ax.set_title(f"({'ab'[col]}) {title} (dashed: followers' influence region)", fontsize=10)
        ax.legend(fontsize=8, loc="lower right")
        ax = axes[1, col]
        plotting.draw_distances(ax, rec)
        ax.axhline(fw.SAFETY_MARGIN_M, color="red", ls="--", lw=0.8, label="required clearance")
        ax.set_ylim(0.0, 250.0)
        ax.set_title(f"({'ab'[col]}) pair distances and clearance to the tower", fontsize=10)
        ax.legend(fontsize=7, ncol=2)
        _fw_report(sc.name, rec, sc)
    fig.suptitle("FW-3 — head-on tower r = 30 m (emulator dynamics in process)", fontsize=11)
    fig.tight_layout()
    return plotting.save(fig, out / "fw3_tower.png")


def main(argv: Sequence[str] | None = None) -> int:
    """Write every figure into ``--out`` and print the numbers each one shows."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory")
    parser.add_argument(
        "--only", nargs="*", default=None, help="figure names: 8 9 10 12 fw1 fw3 (default all)"
    )
    args = parser.parse_args(argv)
    makers = {
        "8": figure_8,
        "9": figure_9,
        "10": figures_10_11,
        "12": figures_12_13,
        "fw1": figure_fw1,
        "fw3": figure_fw3,
    }
    chosen = args.only or list(makers)
    unknown = [c for c in chosen if c not in makers]
    if unknown:
        parser.error(f"unknown figure(s) {unknown}; choose from {sorted(makers)}")
    for name in chosen:
        result = makers[name](args.out)
        for path in result if isinstance(result, list) else [result]:
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
