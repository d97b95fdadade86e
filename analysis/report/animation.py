"""A short animation of a discharge: the axial slice of grains coloured by speed.

The run keeps the frames (``slice_interval``, ``slice_half_width``; schema.SLICE_COLUMNS in
``snapshots.npz``); this module draws them.  Each frame shows the time and the mass inside,
the silo wall and the orifice (red).  GIF always (Pillow, a matplotlib dependency), MP4
where ffmpeg is on PATH.  ``fps`` and ``frames`` (the most frames kept, evenly spaced) are
parameters; at the defaults the default run's GIF stays well under a few MB.
"""
from __future__ import annotations

import os
import shutil

import numpy as np

from analysis.runs.io import Run


def slice_frames(run: Run) -> tuple[np.ndarray, list[np.ndarray]]:
    """(times and masses, one array per frame) of a run loaded with ``snapshots=True``."""
    snaps = run.snapshots or {}
    times = snaps.get("slice_times")
    keys = sorted(k for k in snaps if k.startswith("slice_") and k[6:].isdigit())
    if times is None or not keys:
        raise ValueError(f"{run.path}: no slice frames (the run had slice_interval = 0, or predates them)")
    times = np.asarray(times, float).reshape(-1, 2)
    if len(times) != len(keys):
        raise ValueError(f"{run.path}: {len(keys)} slice frames but {len(times)} frame times (corrupt snapshots.npz)")
    return times, [np.asarray(snaps[k], float) for k in keys]


def animate(run: Run, out_base: str, fps: float = 10.0, frames: int = 60, dpi: int = 80) -> list[str]:
    """Write ``out_base``.gif (and .mp4 with ffmpeg); return the paths written (``_slice_figure`` draws the
    silo, ``_frame_drawer`` each frame, ``_save_animation`` the files)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    if fps <= 0 or frames < 2:
        raise ValueError(f"fps = {fps!r} must be > 0 and frames = {frames!r} at least 2")
    times, all_frames = slice_frames(run)
    pick = np.unique(np.linspace(0, len(all_frames) - 1, min(frames, len(all_frames))).round().astype(int))
    fig, pc, label = _slice_figure(run, all_frames)
    draw = _frame_drawer(run, times, all_frames, pick, pc, label)
    fig.tight_layout()
    anim = animation.FuncAnimation(fig, draw, frames=len(pick), blit=False)
    written = _save_animation(anim, out_base, fps, dpi)
    # the first frame with grains in flight as a PNG, for the README
    draw(min(len(pick) - 1, max(1, len(pick) // 3)))
    png = out_base + "_frame.png"
    fig.savefig(png, dpi=110)
    written.append(png)
    plt.close(fig)
    return written


def _slice_figure(run: Run, all_frames: list):
    """(figure, its empty patch collection of grains coloured by speed, its title): the silo's wall and orifice
    at the scale of every frame."""
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection

    p = run.params
    rs, ro = p.silo_radius * 1e3, 0.5 * p.orifice_diameter * 1e3
    ztop = max(float(f[:, 1].max(initial=0.0)) for f in all_frames) * 1e3 + 1.0
    speeds = np.concatenate([f[:, 2] for f in all_frames])
    vmax = float(np.percentile(speeds, 99)) if speeds.size else 1.0
    norm = matplotlib.colors.Normalize(0.0, vmax or 1.0)
    aspect = (ztop + p.removal_depth * 1e3 + 2) / (2 * rs + 2)
    fig, ax = plt.subplots(figsize=(3.4, min(7.0, 0.9 + 3.0 * aspect)))
    ax.set_xlim(-rs - 1, rs + 1)
    ax.set_ylim(-p.removal_depth * 1e3 - 1, ztop)
    ax.set_aspect("equal")
    ax.plot([-rs, -rs, -ro], [ztop, 0, 0], "k-", lw=2)
    ax.plot([rs, rs, ro], [ztop, 0, 0], "k-", lw=2)
    ax.plot([-ro, ro], [0, 0], color="tab:red", lw=1.5, ls=":")
    ax.set_xlabel("x [mm]", fontsize=8)
    ax.set_ylabel("z [mm]", fontsize=8)
    ax.tick_params(labelsize=7)
    pc = PatchCollection([], cmap="inferno", norm=norm)
    ax.add_collection(pc)
    cb = fig.colorbar(pc, ax=ax, shrink=0.7)
    cb.set_label("speed [m/s]", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    label = ax.set_title("", fontsize=8)
    return fig, pc, label


def _frame_drawer(run: Run, times, all_frames: list, pick, pc, label):
    """draw(i): frame ``pick[i]`` into the patch collection ``pc``, its time and mass into ``label``."""
    from matplotlib.patches import Circle

    p = run.params
    r_mm = p.grain_radius * 1e3

    def draw(i):
        f = all_frames[pick[i]]
        pc.set_paths([Circle((x * 1e3, z * 1e3), r_mm) for x, z in f[:, :2]])
        pc.set_array(f[:, 2])
        t, mass = times[pick[i]]
        label.set_text(f"t = {t:.3f} s   M = {mass * 1e3:.3f} g\n|y| < {p.slice_half_width * 1e3:g} mm"
                       + ("   (steady flow)" if p.feed else ""))
        return pc, label
    return draw


def _save_animation(anim, out_base: str, fps: float, dpi: int) -> list:
    """``out_base``.gif, and .mp4 where ffmpeg is on PATH, each written beside and moved into place."""
    from matplotlib import animation

    os.makedirs(os.path.dirname(os.path.abspath(out_base)), exist_ok=True)
    written = []
    gif = out_base + ".gif"
    anim.save(gif + ".tmp.gif", writer=animation.PillowWriter(fps=fps), dpi=dpi)
    os.replace(gif + ".tmp.gif", gif)
    written.append(gif)
    if shutil.which("ffmpeg"):
        mp4 = out_base + ".mp4"
        anim.save(mp4 + ".tmp.mp4", writer=animation.FFMpegWriter(fps=fps, bitrate=400), dpi=dpi)
        os.replace(mp4 + ".tmp.mp4", mp4)
        written.append(mp4)
    return written
