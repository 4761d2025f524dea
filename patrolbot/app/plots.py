"""The paper's figures from a run log, as PNG files (matplotlib, Agg backend: no screen needed).

Fig. 7 path, Fig. 8 velocities, Fig. 9 tracking errors, and the sliding surfaces. Every time
axis is the trajectory time `t` of the control/reference records (so lockstep and real-time
runs plot alike); other streams are mapped onto it through their timestamps.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from controller.metrics import tracking_errors

from ..errors import IOFailure, MissingDependency
from ..telemetry.runlog import RunLog, Series, pair_index

DPI = 110
SIZE = (8.0, 6.0)
INSTALL_HINT = "pip install 'patrolbot[plots]'"


def have_matplotlib() -> bool:
    """True if matplotlib (the `plots` extra) can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _pyplot() -> Any:
    try:
        import matplotlib
    except ModuleNotFoundError:
        raise MissingDependency(
            f"the figures need matplotlib, which is not installed: {INSTALL_HINT}") from None

    matplotlib.use("Agg", force=True)  # never a GUI: reports run headless
    import matplotlib.pyplot as plt

    return plt


def time_axis(run: RunLog, s: Series) -> np.ndarray:
    """Trajectory time of each record of `s`, through the reference's timestamp -> t mapping."""
    ref = run.get("control/reference")
    stamps = s.stamp_ns.astype(float)
    if ref is None or len(ref) < 2:
        t0 = float(ref.stamp_ns[0]) if ref is not None else float(stamps[0]) if len(stamps) else 0.0
        base = float(ref["t"][0]) if ref is not None else 0.0
        return base + (stamps - t0) / 1e9
    rs, rt = ref.stamp_ns.astype(float), ref["t"]
    order = np.argsort(rs, kind="stable")
    rs, rt = rs[order], rt[order]
    t = np.interp(stamps, rs, rt)
    # outside the reference's span: extend with the host/robot clock rather than clamping
    before, after = stamps < rs[0], stamps > rs[-1]
    t[before] = rt[0] + (stamps[before] - rs[0]) / 1e9
    t[after] = rt[-1] + (stamps[after] - rs[-1]) / 1e9
    return t


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    try:
        fig.savefig(path, dpi=DPI)
    except OSError as exc:
        raise IOFailure(f"{path}: cannot write plot ({exc.strerror})") from None
    finally:
        plt.close(fig)
    return path


def _no_data(ax: Any, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} in this log", ha="center", va="center", transform=ax.transAxes)


def plot_path(run: RunLog, path: Path) -> Path:
    """Fig. 7: desired path vs the estimated pose (and ground truth when the log has it)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=SIZE)
    drawn = False
    for stream, cx, cy, style, label in (
        ("control/reference", "x", "y", dict(color="k", ls="--", lw=1.5), "desired"),
        ("state/odom", "x", "y", dict(color="tab:blue", lw=1.2), "actual (estimated pose)"),
        ("sim/truth", "x", "y", dict(color="tab:red", lw=1.0, alpha=0.8), "actual (ground truth)"),
    ):
        s = run.get(stream)
        if s is not None:
            ax.plot(s[cx], s[cy], label=label, **style)
            drawn = True
    ref = run.get("control/reference")
    if ref is not None:
        ax.plot(ref["x"][:1], ref["y"][:1], "ko", ms=5, label="start of reference")
    if drawn:
        ax.legend(loc="best")
    else:
        _no_data(ax, "pose or reference")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{run.robot}: desired and actual path (cf. paper Fig. 7)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_velocities(run: RunLog, path: Path) -> Path:
    """Fig. 8: v and omega, desired / commanded / measured, over time."""
    plt = _pyplot()
    fig, (av, aw) = plt.subplots(2, 1, figsize=SIZE, sharex=True)
    for stream, label, style in (("control/reference", "desired", dict(color="k", ls="--")),
                                 ("control/command", "commanded", dict(color="tab:orange")),
                                 ("state/odom", "measured", dict(color="tab:blue", alpha=0.8))):
        s = run.get(stream)
        if s is None:
            continue
        t = time_axis(run, s)
        av.plot(t, s["v"], label=label, **style)
        aw.plot(t, s["omega"], label=label, **style)
    for ax, name in ((av, "v [m/s]"), (aw, "ω [rad/s]")):
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="best")
        else:
            _no_data(ax, "velocities")
    aw.set_xlabel("t [s]")
    av.set_title(f"{run.robot}: linear and angular velocity (cf. paper Fig. 8)")
    fig.tight_layout()
    return _save(fig, path)


def plot_errors(run: RunLog, path: Path) -> Path:
    """Fig. 9: xe, ye and theta_e over time (estimated; truth errors dashed when present)."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=SIZE, sharex=True)
    err = run.get("control/error")
    if err is not None:
        t = time_axis(run, err)
        for ax, col, scale in zip(axes, ("xe", "ye", "theta_e"), (1.0, 1.0, 180 / math.pi), strict=True):
            ax.plot(t, err[col] * scale, color="tab:blue", label="estimated pose")
    tr, ref = run.get("sim/truth"), run.get("control/reference")
    if tr is not None and ref is not None:
        idx = pair_index(tr.stamp_ns, ref.stamp_ns)
        k = idx >= 0
        j = idx[k]
        xe, ye, the = tracking_errors(tr["x"][k], tr["y"][k], tr["theta"][k], ref["x"][j], ref["y"][j],
                                      ref["theta"][j])
        for ax, v in zip(axes, (xe, ye, np.degrees(the)), strict=True):
            ax.plot(ref["t"][j], v, color="tab:red", ls="--", lw=1.0, label="ground truth")
    for ax, name in zip(axes, ("xe [m]", "ye [m]", "θe [deg]"), strict=True):
        ax.set_ylabel(name)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.grid(True, alpha=0.3)
        if ax.lines[1:]:
            ax.legend(loc="best")
    if err is None and tr is None:
        _no_data(axes[0], "tracking errors")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"{run.robot}: tracking errors (cf. paper Fig. 9)")
    fig.tight_layout()
    return _save(fig, path)


def plot_surfaces(run: RunLog, path: Path) -> Path:
    """The sliding surfaces s1 and s2 over time."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=SIZE, sharex=True)
    s = run.get("control/surfaces")
    if s is not None:
        t = time_axis(run, s)
        axes[0].plot(t, s["s1"], color="tab:green")
        axes[1].plot(t, s["s2"], color="tab:purple")
    else:
        _no_data(axes[0], "sliding surfaces")
    for ax, name in zip(axes, ("s1", "s2"), strict=True):
        ax.set_ylabel(name)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"{run.robot}: sliding surfaces")
    fig.tight_layout()
    return _save(fig, path)


PLOTS = (("path", plot_path), ("velocities", plot_velocities), ("errors", plot_errors),
         ("surfaces", plot_surfaces))


def _controller(run: RunLog) -> str | None:
    meta = run.metadata.get("controller")
    name = meta.get("name") if isinstance(meta, dict) else None
    if name is None and isinstance(run.result, dict):
        name = run.result.get("controller")
    return name if isinstance(name, str) else None


def plan_plots(run: RunLog) -> tuple[list[str], dict[str, str]]:
    """Which figures fit this log: (names to draw, {name: why it is left out}). A figure with
    nothing to show is not written (a serve log without a run has no tracking errors; Kanayama has
    no sliding surfaces)."""
    has = {k for k in ("control/reference", "control/command", "control/error", "control/surfaces",
                       "state/odom", "sim/truth") if run.get(k) is not None}
    skip: dict[str, str] = {}
    if not has & {"control/reference", "state/odom", "sim/truth"}:
        skip["path"] = "no pose and no reference in this log"
    if not has & {"control/reference", "control/command", "state/odom"}:
        skip["velocities"] = "no velocities in this log"
    if "control/error" not in has and not {"sim/truth", "control/reference"} <= has:
        skip["errors"] = "no tracking run in this log (no control/error records)"
    controller = _controller(run)
    surf = run.get("control/surfaces")
    if controller == "kanayama":
        skip["surfaces"] = "the kanayama controller has no sliding surfaces"
    elif surf is None:
        skip["surfaces"] = "no sliding surfaces in this log (no tracking run)"
    elif not any(np.nanmax(np.abs(surf[k]), initial=0.0) > 0 for k in ("s1", "s2")):
        skip["surfaces"] = "the sliding surfaces are zero throughout"
    return [name for name, _ in PLOTS if name not in skip], skip


def write_plots(run: RunLog, out_dir: str | Path) -> list[Path]:
    """Write the figures that fit the log (`plan_plots`) as `<out_dir>/<name>.png`; the files in
    order. Nothing to draw: no folder is made."""
    _pyplot()  # MissingDependency before anything is written
    names, _ = plan_plots(run)
    if not names:
        return []
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise IOFailure(f"{out}: cannot create the output folder ({exc.strerror})") from None
    return [fn(run, out / f"{name}.png") for name, fn in PLOTS if name in names]


__all__ = ["INSTALL_HINT", "PLOTS", "have_matplotlib", "plan_plots", "plot_errors", "plot_path",
           "plot_surfaces", "plot_velocities", "time_axis", "write_plots"]
