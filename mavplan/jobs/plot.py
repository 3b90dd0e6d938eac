"""Drawing route figures: a path on a map, and sigma(t) against the bound (matplotlib, no pyplot).

`route_figure` builds a `matplotlib.figure.Figure` (12 x 6 in, 120 dpi) with
two panels, side by side, or stacked when the map is wide and flat (north
span under `WIDE_MAP_ASPECT` x east span):

    map     east/north in km about the scenario origin, equal aspect, a km
            scale bar: tower coverage discs with their ids, S, G and the
            goal ball, the straight line S-G (dashed), the predicted path
            and its numbered waypoints W1..WK, and 1-sigma position error
            ellipses from the trajectory covariance every few minutes
            (magnified by a stated factor when they would be too small to
            see); optionally Monte Carlo true tracks.  The extent is the
            route and the coverage of the towers near it (`map_towers`).
    sigma   the predicted sigma(t) [m] against time [min], the bound as a
            horizontal line, what is over it shaded red, steps with tower
            fixes shaded (with the ids of the towers in range), and the
            straight line's sigma(t) for comparison.
    final   (with Monte Carlo results only; the figure is then 15 in wide)
            the flights' true positions at believed arrival, in metres
            about G, with the goal ball and the share inside it.

What is drawn comes in as a `RouteView` and an optional `MonteCarloView`
(mavplan.jobs.route_view; mavplan.jobs.verify_tracks flies the flights).

The figure is built with ``Figure`` and ``FigureCanvasAgg`` only, never
with pyplot, so nothing global changes and nothing opens a window.
matplotlib is an optional dependency (the ``plot`` extra), imported only
when a figure is built; without it a `UsageError` says how to install it.

Every drawn element carries a ``gid`` (``path``, ``tower-disc:<id>``,
``bound``, ``coverage``, ...) so that tests and tools can find it on the
figure object.  `render_figure` turns a figure into PNG, SVG or PDF bytes
(deterministic: no dates, fixed SVG ids) and `write_figure` writes them
atomically, the format following the file's extension.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass

import numpy as np

from ..common.atomic import write_atomic
from ..common.errors import UsageError
from .route_view import MAX_MC_TRACKS, MonteCarloView, RouteView, check_xy

FIGSIZE_IN = (12.0, 6.0)
FIGSIZE_MC_IN = (15.0, 6.0)  # with the Monte Carlo panel
DPI = 120
FIGURE_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
MAX_ELLIPSES = 12  # along the path, at most
ELLIPSE_INTERVALS_MIN = (0.5, 1, 2, 3, 5, 10, 15, 20, 30, 60, 120, 240, 480)
ELLIPSE_TARGET_FRACTION = 0.04  # the largest drawn semi-axis, as a fraction of the map's span
WIDE_MAP_ASPECT = 0.4  # a map flatter than this goes above the sigma panel, not beside it
TOWER_REACH = 0.25  # towers whose coverage is this many route spans from the route set the map's extent
TOWER_DRAW_REACH = 2.0  # and those this close are drawn
MAX_TOWER_LABELS = 200  # more towers than this are drawn without their ids
COVERAGE_LABEL_PT = 7
STRAIGHT_SIGMA_CLIP = 3.0  # the sigma axis shows the straight line's sigma up to this many times the path's

INSTALL_HINT = "mavplan plot needs matplotlib: pip install 'mavplan[plot]'"

# colours (colour-blind safe: Okabe-Ito)
C_TOWER = "#0072B2"
C_PATH = "#D55E00"
C_STRAIGHT = "#555555"
C_START = "#009E73"
C_GOAL = "#CC79A7"
C_BOUND = "#C00000"
C_MC = "#303030"
C_CLOUD = "#000000"


@dataclass(frozen=True, eq=False)
class RouteFigure:
    """A built route figure and what it chose to draw.

    figure              the matplotlib Figure (with an Agg canvas)
    map_ax, sigma_ax    its two panels
    final_ax            the third panel (Monte Carlo final true positions about G), or None
    layout              "columns" (map left, sigma right) or "rows" (a wide map on top)
    ellipse_scale       the 1-sigma ellipses are drawn this many times their size
    ellipse_interval_s  time between two drawn ellipses
    ellipses            how many were drawn
    """

    figure: object
    map_ax: object
    sigma_ax: object
    final_ax: object  # the Monte Carlo final-error panel, or None
    layout: str
    ellipse_scale: float
    ellipse_interval_s: float
    ellipses: int


def require_matplotlib() -> None:
    """Raise the UsageError that names the extra to install when matplotlib is missing."""
    _matplotlib()


def _matplotlib():
    """(Figure, FigureCanvasAgg), or a UsageError naming the extra to install."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise UsageError(INSTALL_HINT) from None
    return Figure, FigureCanvasAgg


# -------------------------------------------------------------- geometry


def _nice_at_most(x: float) -> float:
    """The largest 1, 2 or 5 x 10^k that is <= x (x > 0)."""
    exp = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        v = m * 10.0**exp
        if v <= x * (1 + 1e-12):
            return v
    return 10.0**exp  # pragma: no cover (1 x 10^exp <= x always)


def ellipse_interval_s(duration_s: float) -> float:
    """Time between drawn ellipses: the first round interval giving <= MAX_ELLIPSES of them."""
    for minutes in ELLIPSE_INTERVALS_MIN:
        if duration_s / (60.0 * minutes) <= MAX_ELLIPSES:
            return 60.0 * minutes
    return max(60.0 * ELLIPSE_INTERVALS_MIN[-1], duration_s / MAX_ELLIPSES)


def ellipse_rows(t_s: np.ndarray, interval_s: float) -> np.ndarray:
    """Indices of the rows at t = 0, interval, 2 interval, ... (nearest row), and the last row."""
    t_s = np.asarray(t_s, dtype=float)
    if t_s.size == 0:
        return np.zeros(0, dtype=int)
    marks = np.arange(0.0, t_s[-1] + 1e-9, interval_s)
    rows = np.searchsorted(t_s, marks - 1e-9)
    rows = np.unique(np.clip(rows, 0, t_s.size - 1))
    if rows[-1] != t_s.size - 1:
        rows = np.append(rows, t_s.size - 1)
    return rows


def ellipse_axes(cov_2x2: np.ndarray) -> tuple[float, float, float]:
    """(semi-major [m], semi-minor [m], angle of the major axis [deg, from east, CCW]) of a 1-sigma ellipse."""
    c = 0.5 * (np.asarray(cov_2x2, dtype=float) + np.asarray(cov_2x2, dtype=float).T)
    vals, vecs = np.linalg.eigh(c)
    vals = np.clip(vals, 0.0, None)
    major = vecs[:, 1]
    return float(math.sqrt(vals[1])), float(math.sqrt(vals[0])), float(math.degrees(math.atan2(major[1], major[0])))


def ellipse_scale(max_semi_axis_m: float, span_m: float) -> float:
    """Magnification that makes the largest ellipse ~ELLIPSE_TARGET_FRACTION of the map span (1, 2, 5 x 10^k; >= 1)."""
    if not (max_semi_axis_m > 0.0 and span_m > 0.0):
        return 1.0
    want = ELLIPSE_TARGET_FRACTION * span_m / max_semi_axis_m
    if want < 2.0:
        return 1.0
    return _nice_at_most(want)


def coverage_runs(fixes: np.ndarray) -> list[tuple[int, int]]:
    """Runs of consecutive rows with fixes > 0, as (first, last) row indices, inclusive."""
    on = np.asarray(fixes) > 0
    if on.size == 0:
        return []
    edges = np.diff(np.concatenate(([0], on.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def towers_in_range(scenario, east_m: np.ndarray, north_m: np.ndarray) -> list[str]:
    """Ids of the towers within range of any of the given positions (1 m <= d <= range_m)."""
    ids = []
    for t in scenario.towers:
        d = np.hypot(np.asarray(east_m) - t.east_m, np.asarray(north_m) - t.north_m)
        if np.any((d <= t.range_m) & (d >= 1.0)):
            ids.append(t.id)
    return ids


# ---------------------------------------------------------------- figure


def route_figure(
    scenario,
    waypoints_en,
    trajectory,
    *,
    straight_trajectory=None,
    monte_carlo: MonteCarloView | None = None,
    source: str | None = None,
    figsize_in: tuple[float, float] = FIGSIZE_IN,
    dpi: float = DPI,
):
    """The two-panel figure (map, sigma(t)) of a path and its predicted trajectory, as a `RouteFigure`.

    waypoints_en        (K, 2) [m]: W1..WK between S and G
    trajectory          `mavplan.model.Trajectory` of that path
    straight_trajectory optional Trajectory of the straight line S-G, drawn
                        in the sigma panel for comparison
    monte_carlo         optional `MonteCarloView`: true tracks on the map, and a
                        third panel with the final true positions about G
    source              what the path came from ("planned", a mission file), for the title
    """
    Figure, FigureCanvasAgg = _matplotlib()
    wps = check_xy(waypoints_en, "waypoints_en")
    mc = monte_carlo is not None
    if mc and figsize_in == FIGSIZE_IN:
        figsize_in = FIGSIZE_MC_IN  # room for the third panel
    fig = Figure(figsize=figsize_in, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    x0, x1, y0, y1 = map_extent_m(scenario, wps, trajectory)
    layout = figure_layout((y1 - y0) / max(x1 - x0, 1.0))
    ax_final = None
    if layout == "rows":  # a wide map: map on top, sigma(t) (and the final cloud) under it, legends on the right
        grid = fig.add_gridspec(2, 2 if mc else 1, height_ratios=(1.25, 1.0), width_ratios=(2.6, 1.0) if mc else None)
        ax_map = fig.add_subplot(grid[0, :], label="map")
        ax_sigma = fig.add_subplot(grid[1, 0], label="sigma")
        if mc:
            ax_final = fig.add_subplot(grid[1, 1], label="final")
        outside = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}
        map_legend = sigma_legend = outside
    else:  # side by side, the legends where they hide least
        grid = fig.add_gridspec(1, 3 if mc else 2, width_ratios=(1.25, 1.0, 0.75) if mc else (1.25, 1.0))
        ax_map = fig.add_subplot(grid[0, 0], label="map")
        ax_sigma = fig.add_subplot(grid[0, 1], label="sigma")
        if mc:
            ax_final = fig.add_subplot(grid[0, 2], label="final")
        map_legend = sigma_legend = {"loc": "best"}

    chosen = draw_map(ax_map, scenario, wps, trajectory)
    if mc:
        draw_monte_carlo(ax_map, monte_carlo.tracks_en, monte_carlo.final_true_en)
        draw_final_error(ax_final, scenario, monte_carlo.final_true_en, report=monte_carlo.report)
    ax_map.legend(fontsize=8, framealpha=0.9, **map_legend)
    draw_sigma(ax_sigma, scenario, trajectory, straight_trajectory=straight_trajectory)
    ax_sigma.legend(fontsize=8, framealpha=0.9, **sigma_legend)
    fig.suptitle(figure_title(scenario, trajectory, source=source), fontsize=11)
    # run the constrained layout once and freeze it, so that every render (PNG, SVG, PDF, again) is the same
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    return RouteFigure(figure=fig, map_ax=ax_map, sigma_ax=ax_sigma, final_ax=ax_final, layout=layout, **chosen)


def plot_route(route: RouteView, *, monte_carlo: MonteCarloView | None = None, figsize_in=FIGSIZE_IN, dpi=DPI):
    """`route_figure` of a `RouteView`."""
    return route_figure(
        route.scenario,
        route.waypoints_en,
        route.trajectory,
        straight_trajectory=route.straight_trajectory,
        monte_carlo=monte_carlo,
        source=route.source,
        figsize_in=figsize_in,
        dpi=dpi,
    )


def _route_box_m(scenario, waypoints_en: np.ndarray, trajectory) -> tuple[float, float, float, float]:
    """(east min, east max, north min, north max) [m] of the path, its waypoints, S and G."""
    xs = np.concatenate([trajectory.east_m, waypoints_en[:, 0], [scenario.start_east_m, scenario.goal_east_m]])
    ys = np.concatenate([trajectory.north_m, waypoints_en[:, 1], [scenario.start_north_m, scenario.goal_north_m]])
    return float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max())


def _towers_near(scenario, box: tuple[float, float, float, float], reach_m: float) -> list:
    """The towers whose coverage disc comes within `reach_m` of the box."""
    x0, x1, y0, y1 = box
    near = []
    for t in scenario.towers:
        dx = max(x0 - t.east_m, 0.0, t.east_m - x1)
        dy = max(y0 - t.north_m, 0.0, t.north_m - y1)
        if math.hypot(dx, dy) <= t.range_m + reach_m:
            near.append(t)
    return near


def map_towers(scenario, waypoints_en: np.ndarray, trajectory) -> tuple[list, list]:
    """(towers that set the map's extent, towers drawn).

    The map is about the route: towers whose coverage comes within
    `TOWER_REACH` x the route's span of its box set the extent; those within
    `TOWER_DRAW_REACH` x the span are drawn (they may show at the edges).  A
    regional tower list thousands of km wide does not shrink the route to a dot.
    """
    box = _route_box_m(scenario, waypoints_en, trajectory)
    span = max(box[1] - box[0], box[3] - box[2], 1.0)
    return _towers_near(scenario, box, TOWER_REACH * span), _towers_near(scenario, box, TOWER_DRAW_REACH * span)


def map_extent_m(scenario, waypoints_en: np.ndarray, trajectory) -> tuple[float, float, float, float]:
    """(east min, east max, north min, north max) [m] of the map: the route and the coverage of the towers near it."""
    x0, x1, y0, y1 = _route_box_m(scenario, waypoints_en, trajectory)
    for t in map_towers(scenario, waypoints_en, trajectory)[0]:
        x0, x1 = min(x0, t.east_m - t.range_m), max(x1, t.east_m + t.range_m)
        y0, y1 = min(y0, t.north_m - t.range_m), max(y1, t.north_m + t.range_m)
    return x0, x1, y0, y1


def figure_layout(map_aspect: float) -> str:
    """'rows' for a wide map (north span / east span < WIDE_MAP_ASPECT), else 'columns'."""
    return "rows" if map_aspect < WIDE_MAP_ASPECT else "columns"


def figure_title(scenario, trajectory, *, source: str | None = None) -> str:
    """Two lines: the scenario (and source), then arrival vs straight line, max sigma vs bound, feasibility."""
    bound = scenario.navigation.position_bound_m
    straight_s = scenario.straight_line_time_s
    head = scenario.name if not source else f"{scenario.name} ({source})"
    if trajectory.arrived:
        arrival = f"arrival {trajectory.arrival_time_s / 60.0:.1f} min"
        if straight_s > 0:
            arrival += f" ({(trajectory.arrival_time_s / straight_s - 1.0) * 100.0:+.1f}% vs straight line"
            arrival += f" {straight_s / 60.0:.1f} min)"
    else:
        arrival = f"does not reach the goal within {scenario.max_time_s / 60.0:.0f} min"
    rel = "\u2264" if trajectory.max_sigma_m <= bound else ">"
    sigma = f"max \u03c3 {trajectory.max_sigma_m:.1f} m {rel} bound {bound:g} m"
    verdict = "feasible" if trajectory.feasible else "INFEASIBLE"
    return f"{head}\n{arrival} \u00b7 {sigma} \u00b7 {verdict}"


def draw_map(ax, scenario, waypoints_en: np.ndarray, trajectory) -> dict:
    """Panel 1: towers, S, G, straight line, path, waypoints, ellipses.  Returns what it chose (scale, interval)."""
    from matplotlib.patches import Circle, Ellipse
    from matplotlib.patheffects import withStroke

    km = 1e-3
    halo = [withStroke(linewidth=2.5, foreground="white")]  # labels stay legible over lines and discs
    wps = check_xy(waypoints_en, "waypoints_en")
    s = np.array([scenario.start_east_m, scenario.start_north_m])
    g = np.array([scenario.goal_east_m, scenario.goal_north_m])

    x0, x1, y0, y1 = map_extent_m(scenario, wps, trajectory)
    span_m = max(x1 - x0, y1 - y0, 1.0)  # for the ellipse scale and the scale bar

    # towers (those near the route): coverage discs (light fill), a marker and the id
    towers = map_towers(scenario, wps, trajectory)[1]
    label_towers = len(towers) <= MAX_TOWER_LABELS
    for i, t in enumerate(towers):
        ax.add_patch(
            Circle(
                (t.east_m * km, t.north_m * km),
                t.range_m * km,
                facecolor=C_TOWER,
                alpha=0.10,
                edgecolor="none",
                gid=f"tower-disc:{t.id}",
                label="tower coverage" if i == 0 else None,
                zorder=1,
            )
        )
        ax.add_patch(
            Circle(
                (t.east_m * km, t.north_m * km),
                t.range_m * km,
                facecolor="none",
                edgecolor=C_TOWER,
                alpha=0.45,
                linewidth=0.8,
                gid=f"tower-edge:{t.id}",
                zorder=1,
            )
        )
        margin_m = scenario.planner.coverage_margin_m
        if margin_m > 0.0 and t.range_m > margin_m:
            ax.add_patch(
                Circle(
                    (t.east_m * km, t.north_m * km),
                    (t.range_m - margin_m) * km,
                    facecolor="none",
                    edgecolor=C_TOWER,
                    alpha=0.45,
                    linewidth=0.8,
                    linestyle=":",
                    gid=f"tower-planned-edge:{t.id}",
                    label=f"coverage planned on (\u2212{margin_m:g} m margin)" if i == 0 else None,
                    zorder=1,
                )
            )
        if label_towers:
            ax.annotate(
                t.id, (t.east_m * km, t.north_m * km), xytext=(5, -11), textcoords="offset points",
                fontsize=8, color=C_TOWER, zorder=4, path_effects=halo, gid=f"tower-label:{t.id}",
            )
    if towers:
        te = np.array([t.east_m for t in towers]) * km
        tn = np.array([t.north_m for t in towers]) * km
        ax.plot(te, tn, linestyle="none", marker="^", markersize=6, color=C_TOWER, label="tower", gid="towers",
                zorder=4)

    # straight line S-G, then the path
    ax.plot([s[0] * km, g[0] * km], [s[1] * km, g[1] * km], linestyle="--", linewidth=1.0, color=C_STRAIGHT,
            label="straight line S\u2013G", gid="straight-line", zorder=2)
    ax.plot(trajectory.east_m * km, trajectory.north_m * km, color=C_PATH, linewidth=1.8,
            label="predicted path", gid="path", zorder=3)
    if len(wps):
        ax.plot(wps[:, 0] * km, wps[:, 1] * km, linestyle="none", marker="o", markersize=5,
                markerfacecolor="white", markeredgecolor=C_PATH, markeredgewidth=1.3,
                label="waypoint W1" if len(wps) == 1 else f"waypoints W1\u2013W{len(wps)}", gid="waypoints",
                zorder=5)
        poly = np.vstack([s, wps, g])
        for k, (e, n) in enumerate(wps, start=1):
            # beside the path (along the normal of the turn's mean direction), alternating sides so
            # that close waypoints do not print on each other
            d = poly[k + 1] - poly[k - 1]
            normal = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9)
            off = 10.0 * normal * (1 if k % 2 else -1)
            ax.annotate(f"W{k}", (e * km, n * km), xytext=(off[0], off[1]), textcoords="offset points",
                        ha="center", va="center", fontsize=8, color=C_PATH, zorder=6, path_effects=halo,
                        gid=f"waypoint-label:{k}")

    # 1-sigma ellipses every few minutes
    interval_s = ellipse_interval_s(float(trajectory.t_s[-1]) if trajectory.n_rows else 0.0)
    rows = ellipse_rows(trajectory.t_s, interval_s)
    axes_m = [ellipse_axes(trajectory.covariance[r, :2, :2]) for r in rows]
    max_axis = max((a[0] for a in axes_m), default=0.0)
    scale = ellipse_scale(max_axis, span_m)
    label = "1-\u03c3 ellipse" + (f" \u00d7{scale:g}" if scale != 1.0 else "")
    label += f", every {_minutes(interval_s)}"
    for j, (r, (a, b, ang)) in enumerate(zip(rows, axes_m)):
        ax.add_patch(
            Ellipse(
                (trajectory.east_m[r] * km, trajectory.north_m[r] * km),
                2.0 * a * scale * km,
                2.0 * b * scale * km,
                angle=ang,
                facecolor=_rgba(C_PATH, 0.30),
                edgecolor=C_PATH,
                linewidth=1.0,
                gid="sigma-ellipse",
                label=label if j == 0 else None,
                zorder=3,
            )
        )

    # S, G and the goal ball
    ax.add_patch(Circle((g[0] * km, g[1] * km), scenario.goal_radius_m * km, facecolor=C_GOAL, alpha=0.35,
                        edgecolor=C_GOAL, gid="goal-ball", zorder=4))
    ax.plot([s[0] * km], [s[1] * km], linestyle="none", marker="o", markersize=9, color=C_START,
            markeredgecolor="black", label="start S", gid="start", zorder=7)
    ax.plot([g[0] * km], [g[1] * km], linestyle="none", marker="*", markersize=13, color=C_GOAL,
            markeredgecolor="black", label=f"goal G (ball r = {scenario.goal_radius_m:g} m)", gid="goal", zorder=7)
    for name, p, dy in (("S", s, -14), ("G", g, 8)):
        ax.annotate(name, (p[0] * km, p[1] * km), xytext=(-12, dy), textcoords="offset points", fontsize=10,
                    fontweight="bold", zorder=8, path_effects=halo)

    # the limits: the map's extent (not every drawn disc), a small margin, equal scale on both axes
    ax.ignore_existing_data_limits = True
    ax.update_datalim([(x0 * km, y0 * km), (x1 * km, y1 * km)])
    ax.margins(0.03)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [km]")
    ax.set_ylabel("north [km]")
    ax.set_title("Route (local east/north about the origin)", fontsize=10, pad=14)
    ax.grid(True, linewidth=0.4, alpha=0.5)
    _scale_bar(ax, span_m * km)
    _wind_arrow(ax, scenario)
    return {"ellipse_scale": scale, "ellipse_interval_s": interval_s, "ellipses": len(rows)}


def _rgba(colour: str, alpha: float) -> tuple[float, float, float, float]:
    from matplotlib.colors import to_rgba

    return to_rgba(colour, alpha)


def _minutes(seconds: float) -> str:
    minutes = seconds / 60.0
    return f"{minutes:g} min"


def _wind_arrow(ax, scenario) -> None:
    """The known wind (scenario ``wind:``) as an arrow where the air goes, labelled speed and from-direction."""
    wind = scenario.wind
    if wind.speed_mps <= 0.0:
        return
    we, wn = wind.east_mps / wind.speed_mps, wind.north_mps / wind.speed_mps
    x, y = 0.92, 0.12  # axes fraction, lower right
    ax.annotate("", xy=(x + 0.04 * we, y + 0.04 * wn), xytext=(x - 0.04 * we, y - 0.04 * wn),
                xycoords="axes fraction", arrowprops={"arrowstyle": "-|>", "color": "tab:blue", "lw": 1.8},
                zorder=9, gid="wind-arrow")
    ax.annotate(f"wind {wind.speed_mps:g} m/s from {wind.from_deg:03.0f}\N{DEGREE SIGN}", (x, y - 0.07),
                xycoords="axes fraction", ha="center", va="top", fontsize=8, color="tab:blue", zorder=9)


def _scale_bar(ax, span_km: float) -> None:
    from matplotlib.offsetbox import AnchoredOffsetbox, AuxTransformBox, HPacker, TextArea, VPacker
    from matplotlib.patches import Rectangle

    length_km = _nice_at_most(span_km / 5.0)
    bar = AuxTransformBox(ax.transData)
    bar.add_artist(Rectangle((0, 0), length_km, 0, edgecolor="black", facecolor="black", linewidth=2.5))
    text = TextArea(f"{length_km:g} km", textprops={"fontsize": 8})
    box = VPacker(children=[bar, HPacker(children=[text], align="center", pad=0, sep=0)], align="center",
                  pad=0, sep=3)
    anchored = AnchoredOffsetbox(loc="upper left", child=box, frameon=True, pad=0.4, borderpad=0.6)
    anchored.patch.set_alpha(0.85)
    anchored.set_gid("scale-bar")
    ax.add_artist(anchored)


def draw_sigma(ax, scenario, trajectory, *, straight_trajectory=None) -> None:
    """Panel 2: sigma(t) [m] vs time [min], the bound, shaded coverage, the straight line's sigma."""
    bound = scenario.navigation.position_bound_m
    dt_s = scenario.navigation.dt_s
    t_min = trajectory.t_s / 60.0
    runs = coverage_runs(trajectory.fixes)
    for j, (a, b) in enumerate(runs):
        t0, t1 = trajectory.t_s[a] / 60.0, (trajectory.t_s[b] + dt_s) / 60.0
        ax.axvspan(t0, t1, facecolor=C_TOWER, alpha=0.15, edgecolor="none", gid="coverage",
                   label="tower fixes (in range)" if j == 0 else None, zorder=0)
    if straight_trajectory is not None:
        peak = f" (max {straight_trajectory.max_sigma_m:.1f} m)" if straight_trajectory.n_rows else ""
        ax.plot(straight_trajectory.t_s / 60.0, straight_trajectory.sigma_m, linestyle="--", linewidth=1.0,
                color=C_STRAIGHT, label=f"straight line S\u2013G{peak}", gid="sigma-straight", zorder=2)
    ax.plot(t_min, trajectory.sigma_m, color=C_PATH, linewidth=1.8, label="predicted path", gid="sigma", zorder=3)
    over = trajectory.sigma_m > bound
    if np.any(over):
        ax.fill_between(t_min, bound, trajectory.sigma_m, where=over, interpolate=True, facecolor=C_BOUND,
                        alpha=0.18, edgecolor="none", label="over the bound", gid="over-bound", zorder=1)
    ax.axhline(bound, color=C_BOUND, linestyle="-.", linewidth=1.2, label=f"bound {bound:g} m", gid="bound",
               zorder=2)
    if trajectory.n_rows:
        i = int(np.argmax(trajectory.sigma_m))
        ax.plot([t_min[i]], [trajectory.sigma_m[i]], linestyle="none", marker="o", markersize=5, color=C_PATH,
                gid="sigma-max", zorder=4)
        ax.annotate(f"max {trajectory.sigma_m[i]:.1f} m", (t_min[i], trajectory.sigma_m[i]), xytext=(6, 6),
                    textcoords="offset points", ha="left", va="bottom", fontsize=8, color=C_PATH, zorder=5,
                    bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.8},
                    gid="sigma-max-label")
    if trajectory.arrived:
        ax.axvline(trajectory.arrival_time_s / 60.0, color=C_GOAL, linewidth=1.0, linestyle=":",
                   label=f"arrival {trajectory.arrival_time_s / 60.0:.1f} min", gid="arrival", zorder=2)
    own = max(bound, float(np.max(trajectory.sigma_m)) if trajectory.n_rows else 0.0)
    top = own
    ends = [float(t_min[-1]) if trajectory.n_rows else 1.0]
    if straight_trajectory is not None and straight_trajectory.n_rows:
        # the straight line's sigma is shown up to STRAIGHT_SIGMA_CLIP x the path's scale (its max is in the legend)
        top = max(top, min(float(np.max(straight_trajectory.sigma_m)), STRAIGHT_SIGMA_CLIP * own))
        ends.append(float(straight_trajectory.t_s[-1] / 60.0))
    ax.set_ylim(0.0, 1.15 * top)
    ax.set_xlim(0.0, 1.02 * max(ends))
    _label_coverage(ax, scenario, trajectory, runs, 1.02 * max(ends))
    ax.set_xlabel("time [min]")
    ax.set_ylabel("1-\u03c3 position error \u03c3(t) [m]")
    ax.set_title("Predicted position uncertainty (EKF, tower fixes)", fontsize=10, pad=14)
    ax.grid(True, linewidth=0.4, alpha=0.5)


def _label_coverage(ax, scenario, trajectory, runs, t_max_min: float) -> None:
    """Tower ids at the top of the shaded spans; runs closer than 2% of the axis share a label, crowded ones go."""
    if not runs or t_max_min <= 0:
        return
    groups: list[list[int]] = []
    for a, b in runs:
        if groups and (trajectory.t_s[a] - trajectory.t_s[groups[-1][1]]) / 60.0 < 0.02 * t_max_min:
            groups[-1][1] = b
        else:
            groups.append([a, b])
    fig = ax.get_figure()
    width_in = max(ax.get_position().width * fig.get_figwidth(), 0.5)
    char_frac = 0.6 * COVERAGE_LABEL_PT / 72.0 / width_in  # one character's width, as a fraction of the axis
    last_right = -1.0
    for a, b in groups:
        ids = towers_in_range(scenario, trajectory.east_m[a : b + 1], trajectory.north_m[a : b + 1])
        if not ids:
            continue
        text = ",".join(ids) if len(ids) <= 3 else f"{len(ids)} towers"
        centre = 0.5 * (trajectory.t_s[a] + trajectory.t_s[b]) / 60.0 / t_max_min
        half = 0.5 * char_frac * len(text) + 0.005
        if centre - half < last_right or centre + half > 1.0 + 0.02:
            continue
        last_right = centre + half
        ax.text(max(centre, half), 1.008, text, transform=ax.transAxes, ha="center", va="bottom",
                fontsize=COVERAGE_LABEL_PT, color=C_TOWER, gid="coverage-label", clip_on=False)


def draw_monte_carlo(ax, tracks_en, final_true_en) -> None:
    """Monte Carlo true tracks (thin) and the final true positions (a cloud) on a map axes in km.

    tracks_en: list of (N_i, 2) arrays [m]; final_true_en: (R, 2) [m].  At
    most `MAX_MC_TRACKS` tracks are drawn; the cloud has every run.
    """
    km = 1e-3
    tracks = [check_xy(t, f"tracks_en[{i}]") for i, t in enumerate(tracks_en)]
    final = check_xy(final_true_en, "final_true_en")
    shown = tracks[:MAX_MC_TRACKS]
    runs = max(len(final), len(tracks))
    label = f"true tracks ({len(shown)} flights)" if len(shown) == runs else \
        f"true tracks (first {len(shown)} of {runs} flights)"
    for i, tr in enumerate(shown):
        ax.plot(tr[:, 0] * km, tr[:, 1] * km, color=C_MC, linewidth=0.5, alpha=0.3, gid="mc-track",
                label=label if i == 0 else None, zorder=3.5)
    if len(final):
        ax.plot(final[:, 0] * km, final[:, 1] * km, linestyle="none", marker=".", markersize=2.5, color=C_CLOUD,
                alpha=0.6, gid="mc-final", label=f"final true positions ({len(final)})", zorder=6)


def draw_final_error(ax, scenario, final_true_en, *, report=None) -> None:
    """Panel 3: the final true positions about G [m], the goal ball, and the share inside it."""
    from matplotlib.patches import Circle

    final = check_xy(final_true_en, "final_true_en")
    g = np.array([scenario.goal_east_m, scenario.goal_north_m])
    d = final - g
    r_goal = scenario.goal_radius_m
    inside = float(np.mean(np.hypot(d[:, 0], d[:, 1]) <= r_goal)) if len(d) else math.nan
    ax.add_patch(Circle((0.0, 0.0), r_goal, facecolor=_rgba(C_GOAL, 0.12), edgecolor=C_GOAL, linewidth=1.2,
                        linestyle="--", gid="final-goal-ball"))
    ax.annotate(f"goal ball r = {r_goal:g} m", (0.0, r_goal), xytext=(0, 3), textcoords="offset points",
                ha="center", va="bottom", fontsize=8, color=C_GOAL)
    ax.plot(d[:, 0], d[:, 1], linestyle="none", marker=".", markersize=3, color=C_CLOUD, alpha=0.5,
            gid="final-cloud")
    ax.plot([0.0], [0.0], linestyle="none", marker="*", markersize=11, color=C_GOAL, markeredgecolor="black",
            gid="final-goal")
    ax.annotate("G", (0.0, 0.0), xytext=(6, -12), textcoords="offset points", fontsize=10, fontweight="bold")
    extent = max(1.3 * r_goal, float(np.max(np.abs(d))) * 1.1 if len(d) else 0.0)
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("east of G [m]")
    ax.set_ylabel("north of G [m]")
    runs = report.runs if report is not None else len(d)
    success = report.success_rate if report is not None else inside
    ax.set_title(f"Monte Carlo, {runs} flights: true position at\nbelieved arrival, {success:.1%} in the goal ball",
                 fontsize=10, pad=14)
    ax.grid(True, linewidth=0.4, alpha=0.5)


# ---------------------------------------------------------------- output


def figure_format(path) -> str:
    """'png', 'svg' or 'pdf' from the file's extension, or a UsageError."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    try:
        return FIGURE_FORMATS[ext]
    except KeyError:
        got = f"'{ext}'" if ext else "no extension"
        raise UsageError(
            f"{os.fspath(path)}: cannot write a figure with {got}; figures are {', '.join(FIGURE_FORMATS)}"
        ) from None


def render_figure(fig, fmt: str) -> bytes:
    """The figure as PNG, SVG or PDF bytes, without dates (the same figure gives the same bytes)."""
    import matplotlib

    metadata = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "mavplan"}):
        fig.savefig(buf, format=fmt, dpi=fig.dpi, metadata=metadata)
    return buf.getvalue()


def write_figure(path, fig) -> int:
    """Write `fig` to `path` atomically in the format its extension names; returns the bytes written."""
    data = render_figure(fig, figure_format(path))
    write_atomic(path, data)
    return len(data)
