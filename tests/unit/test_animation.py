"""The slice animation: frames from snapshots.npz, time and mass on each, a small GIF."""
import os

import numpy as np
import pytest

from synthetic import write_run

from analysis.report.animation import animate, slice_frames
from analysis.runs.io import load_run
from yade_scripts.contract import schema


def _with_slices(folder, n_frames, times=None, seed=3):
    rng = np.random.default_rng(seed)
    frames = {}
    for i in range(n_frames):
        k = 300 - 5 * i                              # grains leave: fewer in each frame
        x = rng.uniform(-5e-3, 5e-3, k)
        z = rng.uniform(-2e-3, 12e-3, k)
        frames[f"slice_{i:04d}"] = np.column_stack([x, z, rng.uniform(0, 0.3, k)]).astype(np.float32)
    t = np.arange(n_frames) * 0.02 if times is None else times
    frames["slice_times"] = np.column_stack([t, 2.5e-3 - 1e-3 * t])
    np.savez_compressed(os.path.join(folder, schema.SNAPSHOTS), **frames, slice_columns=np.array(schema.SLICE_COLUMNS))
    return load_run(folder, snapshots=True)


def test_the_gif_has_the_asked_frames_and_stays_small(tmp_path):
    from PIL import Image
    run = _with_slices(write_run(str(tmp_path / "r")), 40)
    times, frames = slice_frames(run)
    assert len(frames) == 40 and times.shape == (40, 2)
    paths = animate(run, str(tmp_path / "out" / "anim"), fps=10, frames=25)
    gif = next(p for p in paths if p.endswith(".gif"))
    with Image.open(gif) as im:
        assert im.n_frames == 25                      # evenly spaced subset of the 40 kept
        assert im.info["duration"] == pytest.approx(1000 / 10, abs=10)   # GIF stores centiseconds
    assert os.path.getsize(gif) < 3e6
    assert any(p.endswith("_frame.png") for p in paths)


def test_frames_and_times_that_disagree_are_refused(tmp_path):
    run = _with_slices(write_run(str(tmp_path / "r")), 5, times=np.arange(4) * 0.02)
    with pytest.raises(ValueError, match="5 slice frames but 4 frame times"):
        slice_frames(run)


def test_a_run_without_slices_says_so(tmp_path):
    run = load_run(write_run(str(tmp_path / "r")), snapshots=True)
    with pytest.raises(ValueError, match="no slice frames"):
        slice_frames(run)
