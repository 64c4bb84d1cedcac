"""Figures of a closed-loop run, in the manner of the paper's Figs. 3-7.

- :func:`plot_topdown`: the traversability map from above, the planned path
  and the ground-truth trajectory coloured by the active kinematic model;
- :func:`plot_position`: x, y, z of the ground truth against the reference;
- :func:`plot_orientation`: roll, pitch, yaw against the reference;
- :func:`plot_drone`: the drone's xyz tracking and a side view;
- :func:`plot_online_moments`: an online-sensing run's map and plan at three
  moments (the first plan, the first replan, the end of the run);
- :func:`render_final` and :func:`render_moment`: MuJoCo pictures of the
  final state and of the legged robot mid-stride.

A legged run (the Go2) also holds its state at every control cycle
(:class:`mmnav.sim.legged.GaitTrace`, 250 Hz, reached as
``result.extra["robot"].trace()``); the tracking figures then draw the
ground truth from it and add a 2 s close-up, where the trot's oscillation
shows, and :func:`save_figures` renders the robot mid-stride.

Every function takes a :class:`mmnav.sim.harness.SimResult` (run with
``keep=True``) and returns a matplotlib Figure; :func:`save_figures` writes
them all as PNG.  Axes in metres, seconds and degrees.
"""

from __future__ import annotations

import os
from typing import Any, Callable

import numpy as np

MODEL_COLOURS = {"unicycle": "tab:blue", "omni": "tab:orange"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _segments_by_model(xy: np.ndarray, models: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Consecutive runs of the same model as (model, points) pairs."""
    out = []
    start = 0
    for k in range(1, len(models) + 1):
        if k == len(models) or models[k] != models[start]:
            out.append((str(models[start]), xy[start:min(k + 1, len(xy))]))
            start = k
    return out


def plot_topdown(result: Any, ax: Any = None) -> Any:
    """Top-down view: map (free/obstacle), path, trajectory coloured by model."""
    plt = _plt()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(10, 6))
    tmap = result.tmap
    if tmap is not None:
        import mmnav

        pts = np.asarray(tmap.points)
        labels = np.asarray(tmap.labels)
        obstacle = labels == getattr(mmnav, "OBSTACLE", 1)
        free = ~obstacle
        step = max(1, int(np.count_nonzero(free) // 60000))
        ax.scatter(pts[free][::step, 0], pts[free][::step, 1], s=0.5, c="0.72", alpha=0.6, rasterized=True)
        ax.plot([], [], "o", color="0.6", ms=4, label="free terrain")
        step = max(1, int(np.count_nonzero(obstacle) // 30000))
        ax.scatter(pts[obstacle][::step, 0], pts[obstacle][::step, 1], s=0.6, c="tab:red", alpha=0.6,
                   rasterized=True)
        ax.plot([], [], "o", color="tab:red", ms=4, label="obstacle")
    if result.plan is not None and getattr(result.plan, "found", False):
        p = np.asarray(result.plan.path)
        ax.plot(p[:, 0], p[:, 1], "k--", lw=1.0, label=f"planned path ({result.planner})")
    log = result.log
    if log is not None and len(log.t):
        seen = set()
        for model, seg in _segments_by_model(log.position[:, :2], log.model):
            ax.plot(seg[:, 0], seg[:, 1], color=MODEL_COLOURS.get(model, "tab:green"), lw=2.2,
                    label=f"ground truth: {model}" if model not in seen else None)
            seen.add(model)
        # body heading every ~1 s
        k = np.arange(0, len(log.t), 50)
        ax.quiver(log.position[k, 0], log.position[k, 1], np.cos(log.rpy[k, 2]), np.sin(log.rpy[k, 2]),
                  angles="xy", scale=25, width=0.003, color="k", alpha=0.6)
    sc = result.scene_obj
    if sc is not None:
        ax.plot(*sc.start[:2], "g^", ms=10, label="start")
        ax.plot(*sc.goal[:2], "r*", ms=14, label="goal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(f"{result.scene}: {result.robot}, {result.planner} + {result.controller} ({result.status})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    (fig if fig is not None else ax.figure).tight_layout()
    return fig if fig is not None else ax.figure


def gait_trace(result: Any) -> tuple[Any, float] | None:
    """(the run's :class:`mmnav.sim.legged.GaitTrace`, its clock's offset [s] from the
    log's) for a legged run, else None.  The log starts after the harness's
    settle; the offset is the trace time that lays the trace's trunk xy and
    yaw best over the log's (least squares over the whole run; for control
    rates that divide the 50 Hz log's the trace holds the log's own samples)."""
    robot = result.extra.get("robot") if result.extra else None
    if robot is None or not callable(getattr(robot, "trace", None)) or result.log is None or len(result.log.t) < 2:
        return None
    trace = robot.trace()
    if len(trace.t) < 2:
        return None
    log = result.log
    xy = trace.position[:, :2]
    yaw = np.unwrap(trace.rpy[:, 2])
    log_yaw = np.unwrap(log.rpy[:, 2])
    best, offset = np.inf, 0.0
    for c in trace.t[trace.t + log.t[-1] <= trace.t[-1] + 0.1]:  # the trace may end a control period early
        tt = log.t + c
        err = (np.sum((np.interp(tt, trace.t, xy[:, 0]) - log.position[:, 0]) ** 2)
               + np.sum((np.interp(tt, trace.t, xy[:, 1]) - log.position[:, 1]) ** 2)
               + 0.1 * np.sum((np.interp(tt, trace.t, yaw) - log_yaw) ** 2))
        if err < best:
            best, offset = err, float(c)
    return trace, offset


def _trace_series(result: Any, series: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(t [s] on the log's clock, (N, 3) reference-point position [m] or roll/pitch/yaw [rad]) of the
    run's gait trace, or None."""
    found = gait_trace(result)
    if found is None:
        return None
    trace, offset = found
    keep = trace.t >= offset - 1e-9
    t = trace.t[keep] - offset
    if series == "position":
        drop = float(result.extra["robot"].reference_offset())
        return t, trace.position[keep] - np.array([0.0, 0.0, drop])
    rpy = trace.rpy[keep]
    rpy[:, 2] = np.unwrap(rpy[:, 2])
    return t, rpy


def _tracking(result: Any, series: str) -> Any:
    plt = _plt()
    log, ref = result.log, result.reference
    fine = _trace_series(result, series)
    if fine is None:
        fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True, squeeze=False)
    else:
        fig, axes = plt.subplots(3, 2, figsize=(11, 7), sharex="col", squeeze=False,
                                 gridspec_kw={"width_ratios": [3, 1]})
    if series == "position":
        truth = log.position
        reference = np.asarray(ref.position) if ref is not None else None
        labels, unit, scale = ("x", "y", "z"), "m", 1.0
    else:
        truth = log.rpy
        reference = np.column_stack([ref.roll, ref.pitch, ref.yaw]) if ref is not None else None
        labels, unit, scale = ("roll", "pitch", "yaw"), "deg", 180.0 / np.pi
    t_truth, truth_label = log.t, "ground truth"
    if fine is not None:
        t_truth, truth = fine
        truth_label = f"ground truth ({1.0 / float(np.median(np.diff(t_truth))):.0f} Hz)"
    window = _close_up_window(t_truth)
    for i in range(3):
        for j, ax in enumerate(axes[i]):
            if reference is not None:
                ax.plot(ref.t, reference[:, i] * scale, "k--", lw=1.2, label="reference")
            ax.plot(t_truth, truth[:, i] * scale, color="tab:blue", lw=0.9 if fine is not None else 1.2,
                    label=truth_label)
            ax.grid(alpha=0.3)
            if j == 1:
                shown = [(t_truth, truth[:, i] * scale)]
                if reference is not None:
                    shown.append((np.asarray(ref.t), reference[:, i] * scale))
                _zoom(ax, shown, window)
        axes[i][0].set_ylabel(f"{labels[i]} [{unit}]")
    axes[0][0].legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    if fine is not None:
        axes[0][1].set_title(f"close-up: {window[1] - window[0]:.0f} s of trot", fontsize=9)
    what = "Body position" if series == "position" else "Body orientation"
    fig.suptitle(f"{what} tracking vs. reference ({result.scene}, {result.robot}, {result.controller})")
    fig.tight_layout()
    return fig


def _close_up_window(t: np.ndarray, length: float = 2.0) -> tuple[float, float]:
    """[s] a ``length`` window centred in the run (the whole run if shorter)."""
    if len(t) == 0 or t[-1] - t[0] <= length:
        return (float(t[0]), float(t[-1])) if len(t) else (0.0, length)
    mid = 0.5 * (t[0] + t[-1])
    return float(mid - 0.5 * length), float(mid + 0.5 * length)


def _zoom(ax: Any, series: list[tuple[np.ndarray, np.ndarray]], window: tuple[float, float]) -> None:
    """Limit ``ax`` to ``window`` and to the y range of the (t, y) ``series`` in it (5% margins)."""
    ax.set_xlim(*window)
    values = [y[(t >= window[0]) & (t <= window[1])] for t, y in series]
    values = [v for v in values if len(v)]
    if values:
        lo, hi = float(min(v.min() for v in values)), float(max(v.max() for v in values))
        pad = 0.05 * max(hi - lo, 1e-6)
        ax.set_ylim(lo - pad, hi + pad)


def plot_position(result: Any) -> Any:
    """x, y, z [m] of the ground truth against the reference, over time."""
    return _tracking(result, "position")


def plot_orientation(result: Any) -> Any:
    """roll, pitch, yaw [deg] of the ground truth against the reference."""
    return _tracking(result, "orientation")


def plot_drone(result: Any) -> Any:
    """The drone's xyz tracking plus a side view (x-z) of the flown path."""
    plt = _plt()
    log, ref = result.log, result.reference
    fig = plt.figure(figsize=(11, 6))
    for i, lab in enumerate("xyz"):
        ax = fig.add_subplot(3, 2, 2 * i + 1)
        if ref is not None:
            ax.plot(ref.t, np.asarray(ref.position)[:, i], "k--", lw=1.2, label="reference")
        ax.plot(log.t, log.position[:, i], color="tab:blue", lw=1.2, label="ground truth")
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=8)
    ax.set_xlabel("t [s]")
    ax = fig.add_subplot(1, 2, 2)
    if result.tmap is not None:
        pts = np.asarray(result.tmap.points)
        if result.plan is not None and getattr(result.plan, "found", False):
            # only the slab of the map within 0.3 m (in y) of the path: a section along the flight
            p = np.asarray(result.plan.path)
            order = np.argsort(p[:, 0])
            y_path = np.interp(pts[:, 0], p[order, 0], p[order, 1])
            pts = pts[np.abs(pts[:, 1] - y_path) < 0.3]
        step = max(1, len(pts) // 60000)
        ax.scatter(pts[::step, 0], pts[::step, 2], s=0.5, c="0.5", rasterized=True)
    if result.plan is not None and getattr(result.plan, "found", False):
        p = np.asarray(result.plan.path)
        ax.plot(p[:, 0], p[:, 2], "k--", lw=1.0, label="planned path")
    ax.plot(log.position[:, 0], log.position[:, 2], color="tab:orange", lw=2, label="ground truth")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("section along the path (map points within 0.3 m)")
    fig.suptitle(f"Drone position tracking vs. reference ({result.scene}, {result.status})")
    fig.tight_layout()
    return fig


def render_final(result: Any, path: str, width: int = 960, height: int = 720) -> str | None:
    """Render the run's final MuJoCo state to ``path`` (PNG) with an oblique
    camera over the scene.  Needs an OpenGL context (``MUJOCO_GL=egl`` or
    ``osmesa``); returns None, rendering nothing, where none is available."""
    model, data = result.extra.get("model"), result.extra.get("data")
    if model is None or data is None or not os.environ.get("MUJOCO_GL"):
        return None
    import mujoco

    cam = mujoco.MjvCamera()
    sc = result.scene_obj
    centre = 0.5 * (np.asarray(sc.start) + np.asarray(sc.goal)) if sc is not None else np.zeros(3)
    span = float(np.linalg.norm(np.asarray(sc.goal) - np.asarray(sc.start))) if sc is not None else 5.0
    cam.lookat[:] = centre
    cam.distance = 1.4 * span + 3.0
    cam.elevation = -50.0
    cam.azimuth = 235.0
    return _render_png(model, data, cam, path, width, height)


def _render_png(model: Any, data: Any, cam: Any, path: str, width: int, height: int,
                option: Any = None) -> str | None:
    """Render ``data`` seen by ``cam`` to ``path`` (PNG); None where no GL context opens."""
    try:
        import mujoco

        renderer = mujoco.Renderer(model, height, width)
        if option is None:
            renderer.update_scene(data, cam)
        else:
            renderer.update_scene(data, cam, scene_option=option)
        image = renderer.render()
        renderer.close()
    except Exception:  # no GL context on this machine: the picture is optional
        return None
    plt = _plt()
    plt.imsave(path, image)
    return path


def mid_stride_time(result: Any) -> float | None:
    """[s, the log's clock] a moment of a legged run with two feet half way through their
    swing, nearest the middle of the run; None without a gait trace or a swing."""
    found = gait_trace(result)
    if found is None:
        return None
    trace, offset = found
    t = trace.t - offset
    swinging = (~trace.stance).sum(axis=1) == 2
    phase = np.where(trace.stance, 0.0, trace.swing_phase).max(axis=1)
    ok = np.nonzero(swinging & (t >= 0.0) & (np.abs(phase - 0.5) < 0.1))[0]
    if not len(ok):
        return None
    k = ok[np.argmin(np.abs(t[ok] - 0.5 * t[-1]))]
    return float(t[k])


def render_moment(result: Any, t: float, path: str, width: int = 960, height: int = 720) -> str | None:
    """Render a legged run's robot at time ``t`` [s, the log's clock] to ``path`` (PNG):
    the state of its gait trace nearest ``t`` (``result.extra["robot"].trace()``), a
    camera beside the trunk, the collision geometry shown (the vendored Go2 has no
    visual meshes).  Needs an OpenGL context (``MUJOCO_GL=egl`` or ``osmesa``);
    returns None, rendering nothing, where none is available.  ``ValueError`` for a
    run without a gait trace or a ``t`` outside the run."""
    found = gait_trace(result)
    if found is None:
        raise ValueError("render_moment needs a legged run with a gait trace (result.extra['robot'].trace())")
    trace, offset = found
    end = float(trace.t[-1] - offset)
    if not 0.0 <= t <= end + 1e-9:
        raise ValueError(f"t must lie in the run, [0, {end:.3f}] s, got {t}")
    model = result.extra.get("model")
    if model is None or not os.environ.get("MUJOCO_GL"):
        return None
    k = int(np.argmin(np.abs(trace.t - (t + offset))))
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = trace.qpos[k]
    mujoco.mj_forward(model, data)
    option = mujoco.MjvOption()
    option.geomgroup[3] = 1  # the collision geoms: the robot's only geometry
    cam = mujoco.MjvCamera()
    cam.lookat[:] = trace.position[k]
    cam.distance, cam.elevation = 1.6, -15.0
    cam.azimuth = float(np.degrees(trace.rpy[k, 2])) + 120.0
    return _render_png(model, data, cam, path, width, height, option)


def _moments(snapshots: list[Any]) -> list[Any]:
    """Up to three snapshots: the first plan, the first replan and the last (the end of the run)."""
    idx = sorted({0, min(1, len(snapshots) - 1), len(snapshots) - 1})
    return [snapshots[i] for i in idx]


def _draw_moment(ax: Any, result: Any, t: float, tmap: Any, path: np.ndarray) -> None:
    """One panel: the online map at ``t`` [s] (free grey, obstacle red), the plan, the truth so far."""
    import mmnav

    pts, labels = np.asarray(tmap.points), np.asarray(tmap.labels)
    obstacle = labels == mmnav.OBSTACLE
    for mask, colour, n in ((~obstacle, "0.72", 40000), (obstacle, "tab:red", 20000)):
        step = max(1, int(np.count_nonzero(mask) // n))
        ax.scatter(pts[mask][::step, 0], pts[mask][::step, 1], s=0.4, c=colour, alpha=0.6, rasterized=True)
    ax.plot(path[:, 0], path[:, 1], "k--", lw=1.2, label="plan")
    log = result.log
    if log is not None and len(log.t):
        k = int(np.searchsorted(log.t, t, side="right"))
        ax.plot(log.position[:k, 0], log.position[:k, 1], color="tab:blue", lw=2.0, label="driven")
        if k:
            ax.plot(*log.position[k - 1, :2], "bo", ms=6)
    sc = result.scene_obj
    if sc is not None:
        ax.plot(*sc.goal[:2], "r*", ms=12, label="goal")
        for b in sc.boxes:
            if b.name in sc.appeared:
                c = np.asarray(b.center)
                ax.add_patch(_box_patch(b, edge="tab:purple"))
                ax.annotate("changed", c[:2], fontsize=6, color="tab:purple")
    ax.set_title(f"t = {t:.1f} s")
    ax.set_xlabel("x [m]")
    ax.set_aspect("equal")


def _box_patch(box: Any, edge: str) -> Any:
    """A box's footprint outline (matplotlib Polygon)."""
    from matplotlib.patches import Polygon

    hx, hy = box.half_size[0], box.half_size[1]
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s_ = np.cos(box.yaw), np.sin(box.yaw)
    xy = corners @ np.array([[c, s_], [-s_, c]]) + np.asarray(box.center[:2])
    return Polygon(xy, closed=True, fill=False, edgecolor=edge, lw=1.2, ls=":")


def plot_online_moments(result: Any) -> Any:
    """The online map and the plan at three moments of an online-sensing run
    (``result.snapshots``: first plan, first replan, end of the run), with the
    ground truth driven until then; the boxes that changed since the survey
    are outlined (truth, for the reader only)."""
    plt = _plt()
    moments = _moments(result.snapshots)
    fig, axes = plt.subplots(1, len(moments), figsize=(5.2 * len(moments), 4.6), squeeze=False)
    for ax, (t, tmap, path) in zip(axes[0], moments):
        _draw_moment(ax, result, t, tmap, path)
    axes[0][0].set_ylabel("y [m]")
    axes[0][0].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"{result.scene} (seed {result.seed}), online sensing: {result.replans} replans, "
                 f"{result.status}")
    fig.tight_layout()
    return fig


def save_online_moments(result: Any, path: str) -> str:
    """Write :func:`plot_online_moments` as PNG to ``path``; returns it."""
    plt = _plt()
    fig = plot_online_moments(result)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def save_figures(result: Any, outdir: str | os.PathLike[str], prefix: str = "") -> list[str]:
    """Write every applicable figure of ``result`` as PNG; returns the paths.  An
    online-sensing run gets the top-down view and its three moments (no tracking
    figures: it has no single reference)."""
    plt = _plt()
    os.makedirs(outdir, exist_ok=True)
    out = []
    figs: list[tuple[str, Callable[[Any], Any]]] = [("topdown", plot_topdown)]
    if getattr(result, "sensing", "survey") == "online":
        if result.snapshots:
            figs.append(("online_moments", plot_online_moments))
    elif result.log is not None and len(result.log.t):
        figs += [("position", plot_position), ("orientation", plot_orientation)]
        if result.scene == "drone" or (result.scene_obj is not None and result.scene_obj.robot == "x3"):
            figs.append(("drone_xyz", plot_drone))
    for name, fn in figs:
        fig = fn(result)
        path = os.path.join(os.fspath(outdir), f"{prefix}{name}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        out.append(path)
    rendered = render_final(result, os.path.join(os.fspath(outdir), f"{prefix}final_state.png"))
    if rendered:
        out.append(rendered)
    moment = mid_stride_time(result)
    if moment is not None:
        rendered = render_moment(result, moment, os.path.join(os.fspath(outdir), f"{prefix}mid_stride.png"))
        if rendered:
            out.append(rendered)
    return out
