"""Tests for adoc_cvx.viz: the drawn data equal the inputs, files are valid and atomic."""

from __future__ import annotations

import os

import numpy as np
import pytest
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure
from PIL import Image
from scipy.stats import multivariate_normal

from adoc_cvx.ot import GMM
from adoc_cvx.viz import (
    pdf_grid,
    plot_method_comparison,
    plot_pdf_snapshots,
    plot_scenario,
    plot_time_series,
    plot_trajectories,
    save_animation,
    save_figure,
)
from adoc_cvx.world import OccupancyGrid

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def make_grid(seed: int = 0, shape: tuple[int, int] = (12, 16), res: float = 0.5) -> OccupancyGrid:
    occ = np.zeros(shape, dtype=bool)
    occ[3:9, 7:9] = True  # a wall
    rng = np.random.default_rng(seed)
    occ |= rng.random(shape) < 0.05
    return OccupancyGrid(occ, res)


def make_gmm(shift: float = 0.0) -> GMM:
    return GMM(
        [0.3, 0.7],
        [[2.0 + shift, 2.0], [5.0 + shift, 4.0]],
        [[[0.4, 0.1], [0.1, 0.3]], [[0.6, 0.0], [0.0, 0.5]]],
    )


def scipy_mixture(gmm: GMM, points: np.ndarray) -> np.ndarray:
    return sum(
        w * multivariate_normal(m, c).pdf(points)
        for w, m, c in zip(gmm.weights, gmm.means, gmm.covariances, strict=True)
    )


def pixel_centres(image) -> np.ndarray:
    """Pixel centres of an image drawn with origin='lower', from its extent and shape."""
    x0, x1, y0, y1 = image.get_extent()
    ny, nx = image.get_array().shape
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def random_walk(t: int, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    start = rng.uniform([0.5, 0.5], [3.0, 5.5], size=(n, 2))
    return start[None] + np.cumsum(rng.normal(scale=0.1, size=(t, n, 2)), axis=0)


def test_pdf_grid_matches_scipy_at_pixel_centres() -> None:
    gmm = make_gmm()
    density = pdf_grid(gmm, (0.0, 8.0, 0.0, 6.0), pixels=40)
    assert density.shape == (30, 40)
    xs = (np.arange(40) + 0.5) * 0.2
    ys = (np.arange(30) + 0.5) * 0.2
    gx, gy = np.meshgrid(xs, ys)
    ref = scipy_mixture(gmm, np.column_stack([gx.ravel(), gy.ravel()])).reshape(30, 40)
    np.testing.assert_allclose(density, ref, rtol=1e-10)
    # a Riemann sum over a box that holds the mass is close to one
    big = pdf_grid(gmm, (-6.0, 14.0, -6.0, 12.0), pixels=400)
    assert big.sum() * (20.0 / big.shape[1]) * (18.0 / big.shape[0]) == pytest.approx(1, abs=1e-3)


def test_pdf_grid_rejects_bad_extent() -> None:
    with pytest.raises(ValueError, match="extent"):
        pdf_grid(make_gmm(), (1.0, 1.0, 0.0, 2.0))


def test_plot_scenario_panels_carry_densities_and_maps() -> None:
    initial, goal = make_gmm(), make_gmm(shift=1.5)
    prior, truth = make_grid(0), make_grid(1)
    fig = plot_scenario(initial, goal, prior, truth, pixels=50)
    assert isinstance(fig, Figure)
    axes = fig.axes
    assert len(axes) == 4
    for ax, gmm in ((axes[0], initial), (axes[1], goal)):
        (image,) = ax.images
        ref = scipy_mixture(gmm, pixel_centres(image)).reshape(image.get_array().shape)
        np.testing.assert_allclose(image.get_array(), ref, rtol=1e-10)
        assert tuple(image.get_extent()) == truth.extent
    for ax, grid in ((axes[2], prior), (axes[3], truth)):
        (image,) = ax.images
        np.testing.assert_array_equal(np.asarray(image.get_array()), grid.occupied)
        assert tuple(image.get_extent()) == grid.extent
        assert image.origin == "lower"
    assert [ax.get_title()[:3] for ax in axes] == ["(a)", "(b)", "(c)", "(d)"]


@pytest.mark.parametrize("n", [1, 4, 5])
def test_plot_pdf_snapshots_one_axes_per_snapshot(n: int) -> None:
    pdfs = [make_gmm(shift=0.5 * k) for k in range(n)]
    maps = [make_grid(k) for k in range(n)]
    steps = [100 * k for k in range(n)]
    fig = plot_pdf_snapshots(pdfs, maps, steps, dt=0.01, pixels=32)
    assert len(fig.axes) == n
    for ax, pdf, grid, step in zip(fig.axes, pdfs, maps, steps, strict=True):
        density, overlay = ax.images
        ref = scipy_mixture(pdf, pixel_centres(density)).reshape(density.get_array().shape)
        np.testing.assert_allclose(density.get_array(), ref, rtol=1e-10)
        data = overlay.get_array()
        # the overlay shows exactly the occupied cells; free cells are masked out
        np.testing.assert_array_equal(np.ma.getmaskarray(data), ~grid.occupied)
        assert f"t = {step * 0.01:.2f} h" in ax.get_title()


def test_plot_pdf_snapshots_rejects_mismatched_lengths() -> None:
    with pytest.raises(ValueError, match="equal lengths"):
        plot_pdf_snapshots([make_gmm()] * 2, [make_grid()], [0, 1], dt=0.01)


def collections(ax):
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    scatters = [c for c in ax.collections if isinstance(c, PathCollection)]
    return lines, scatters


def test_plot_trajectories_lines_and_markers_equal_positions() -> None:
    pos = random_walk(25, 7)
    grid = make_grid()
    fig = plot_trajectories(pos, grid, title="ADOC")
    (ax,) = fig.axes
    (image,) = ax.images
    np.testing.assert_array_equal(np.asarray(image.get_array()), grid.occupied)
    (lines,), (starts, ends) = collections(ax)
    segments = lines.get_segments()
    assert len(segments) == 7
    for i, seg in enumerate(segments):
        np.testing.assert_allclose(seg, pos[:, i])
    np.testing.assert_allclose(starts.get_offsets(), pos[0])
    np.testing.assert_allclose(ends.get_offsets(), pos[-1])
    assert (starts.get_label(), ends.get_label()) == ("start", "end")
    # start circles are hollow, end diamonds are filled
    assert starts.get_facecolors().size == 0
    assert ends.get_facecolors().shape == (7, 4)
    assert ax.get_title() == "ADOC"


def test_plot_trajectories_subsamples_robots_and_steps() -> None:
    pos = random_walk(10, 50)
    fig = plot_trajectories(pos, make_grid(), max_robots=5, every=4)
    (lines,), (starts, ends) = collections(fig.axes[0])
    robots = np.linspace(0, 49, 5).round().astype(int)
    segments = lines.get_segments()
    assert len(segments) == 5
    for seg, r in zip(segments, robots, strict=True):
        np.testing.assert_allclose(seg, pos[[0, 4, 8, 9], r])  # the last step is kept
    np.testing.assert_allclose(ends.get_offsets(), pos[-1, robots])


def test_plot_trajectories_draws_into_given_axes() -> None:
    fig = Figure()
    ax = fig.subplots()
    out = plot_trajectories(random_walk(5, 3), make_grid(), ax=ax)
    assert out is fig
    assert fig.axes == [ax]


def test_plot_trajectories_rejects_bad_shape() -> None:
    with pytest.raises(ValueError, match=r"\(T, N, 2\)"):
        plot_trajectories(np.zeros((5, 3)), make_grid())


def test_plot_method_comparison_one_panel_per_method() -> None:
    trajectories = {name: random_walk(8, 4, seed=k) for k, name in enumerate(["ADOC", "SPP"])}
    maps = {"ADOC": make_grid(0), "SPP": make_grid(1)}
    fig = plot_method_comparison(trajectories, maps)
    assert len(fig.axes) == 2
    for ax, name in zip(fig.axes, trajectories, strict=True):
        assert ax.get_title().endswith(name)
        np.testing.assert_array_equal(np.asarray(ax.images[0].get_array()), maps[name].occupied)
        (lines,), _ = collections(ax)
        for i, seg in enumerate(lines.get_segments()):
            np.testing.assert_allclose(seg, trajectories[name][:, i])
    with pytest.raises(ValueError, match="SPP"):
        plot_method_comparison(trajectories, {"ADOC": make_grid()})


def test_plot_time_series_line_data() -> None:
    steps = np.arange(0, 50, 5)
    dist = np.linspace(3.0, 0.1, steps.size)
    frac = np.linspace(0.0, 1.0, steps.size)
    fig = plot_time_series(steps, dist, frac, dt=0.01)
    ax_dist, ax_frac = fig.axes
    for ax, values in ((ax_dist, dist), (ax_frac, frac)):
        (line,) = ax.lines
        np.testing.assert_allclose(line.get_xdata(), steps * 0.01)
        np.testing.assert_allclose(line.get_ydata(), values)
    with pytest.raises(ValueError, match="equal length"):
        plot_time_series(steps, dist[:-1], frac, dt=0.01)


def test_save_figure_writes_valid_png_atomically(tmp_path) -> None:
    fig = plot_time_series([0, 1, 2], [1.0, 0.5, 0.2], [0.0, 0.5, 1.0], dt=0.01)
    target = tmp_path / "sub" / "series.png"
    out = save_figure(fig, target, dpi=50)
    assert out == target
    assert target.read_bytes()[:8] == PNG_MAGIC
    with Image.open(target) as im:
        assert im.format == "PNG"
        assert im.size == (350, 250)  # figsize (7, 5) at 50 dpi
    assert os.listdir(target.parent) == ["series.png"]


def test_save_figure_failure_leaves_target_and_no_temp(tmp_path, monkeypatch) -> None:
    fig = plot_time_series([0, 1], [1.0, 0.5], [0.0, 1.0], dt=0.01)
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")

    def broken_savefig(fname, **kwargs):
        with open(fname, "wb") as fh:
            fh.write(PNG_MAGIC)  # a partial file, then a failure
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", broken_savefig)
    with pytest.raises(RuntimeError, match="disk full"):
        save_figure(fig, target)
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["fig.png"]


def test_save_figure_rejects_unknown_extension(tmp_path) -> None:
    fig = plot_time_series([0, 1], [1.0, 0.5], [0.0, 1.0], dt=0.01)
    with pytest.raises(ValueError, match="'xyz'"):
        save_figure(fig, tmp_path / "fig.xyz")
    assert os.listdir(tmp_path) == []


def test_save_animation_writes_gif_with_expected_frames(tmp_path) -> None:
    pos = random_walk(23, 6)
    grids = [make_grid(0)] * 12 + [make_grid(1)] * 11  # the map changes mid-run
    target = tmp_path / "run.gif"
    out = save_animation(pos, grids, target, fps=5, every=5, dt=0.01, dpi=30)
    assert out == target
    assert target.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    with Image.open(target) as im:
        assert im.format == "GIF"
        assert im.n_frames == 6  # steps 0, 5, 10, 15, 20 and the last, 22
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=int))
    # robots move between frames, so consecutive frames differ
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(frames, frames[1:], strict=False))
    assert os.listdir(tmp_path) == ["run.gif"]


def test_save_animation_map_snapshots_follow_map_steps(tmp_path, monkeypatch) -> None:
    import adoc_cvx.viz.animation as plotting

    pos = random_walk(20, 4)
    grids = [make_grid(0), make_grid(1), make_grid(2)]
    drawn: list[np.ndarray] = []
    original = plotting._maps_for_frames

    def spy(*args, **kwargs):
        out = original(*args, **kwargs)
        drawn.extend(g.occupied for g in out)
        return out

    monkeypatch.setattr(plotting, "_maps_for_frames", spy)
    save_animation(pos, grids, tmp_path / "a.gif", every=4, map_steps=[0, 5, 12], dpi=30)
    # frames at rows 0, 4, 8, 12, 16, 19 -> snapshots 0, 0, 1, 2, 2, 2
    expected = [grids[i].occupied for i in (0, 0, 1, 2, 2, 2)]
    assert len(drawn) == len(expected)
    for got, want in zip(drawn, expected, strict=True):
        np.testing.assert_array_equal(got, want)
    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == 6
    # robots standing still: consecutive frames differ exactly where the map changes
    still = np.repeat(pos[:1], 20, axis=0)
    save_animation(still, grids, tmp_path / "s.gif", every=4, map_steps=[0, 5, 12], dpi=30)
    with Image.open(tmp_path / "s.gif") as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=int))
    # frames 0-1 show snapshot 0, 2 snapshot 1, 3-5 snapshot 2 (Pillow may merge identical
    # consecutive frames), so there are exactly three distinct consecutive images
    changed = [bool(np.any(a != b)) for a, b in zip(frames, frames[1:], strict=False)]
    assert 1 + sum(changed) == 3
    with pytest.raises(ValueError, match="non-decreasing"):
        save_animation(pos, grids, tmp_path / "b.gif", map_steps=[0, 12, 5])
    with pytest.raises(ValueError, match="one step per map"):
        save_animation(pos, grids, tmp_path / "b.gif", map_steps=[0, 5])


def test_save_animation_validates_inputs(tmp_path) -> None:
    pos = random_walk(5, 3)
    with pytest.raises(ValueError, match=r"\.gif"):
        save_animation(pos, make_grid(), tmp_path / "run.mp4")
    with pytest.raises(ValueError, match="one per step"):
        save_animation(pos, [make_grid()] * 4, tmp_path / "run.gif")
    assert os.listdir(tmp_path) == []


# --- interrupted and durable figure writes (adoc_cvx.io.atomic_save) -----------------------


def _interrupt_savefig(fig: Figure, monkeypatch) -> None:
    def interrupted(fname, **kwargs):
        with open(fname, "wb") as fh:
            fh.write(PNG_MAGIC)  # half a file, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(fig, "savefig", interrupted)


def _interrupt_third_frame(monkeypatch) -> None:
    from matplotlib.animation import PillowWriter

    calls = {"n": 0}
    grab = PillowWriter.grab_frame

    def grab_frame(self, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        grab(self, **kwargs)

    monkeypatch.setattr(PillowWriter, "grab_frame", grab_frame)


def test_figure_write_interrupted_midway_leaves_no_file(tmp_path, monkeypatch) -> None:
    fig = plot_time_series([0, 1], [1.0, 0.5], [0.0, 1.0], dt=0.01)
    _interrupt_savefig(fig, monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        save_figure(fig, tmp_path / "fig.png")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("existing", [None, b"old gif"])
def test_animation_interrupted_midway_leaves_no_file(tmp_path, monkeypatch, existing) -> None:
    target = tmp_path / "run.gif"
    if existing is not None:
        target.write_bytes(existing)
    _interrupt_third_frame(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        save_animation(random_walk(12, 3), make_grid(), target, every=2, dpi=30)
    if existing is None:
        assert os.listdir(tmp_path) == []
    else:
        assert os.listdir(tmp_path) == ["run.gif"] and target.read_bytes() == existing


def _save_png(target) -> None:
    save_figure(plot_time_series([0, 1], [1.0, 0.5], [0.0, 1.0], dt=0.01), target, dpi=30)


def _save_gif(target) -> None:
    save_animation(random_walk(6, 3), make_grid(), target, every=2, dpi=30)


@pytest.mark.parametrize(("save", "name"), [(_save_png, "f.png"), (_save_gif, "a.gif")])
def test_figure_writes_are_fsynced_before_the_rename(tmp_path, monkeypatch, save, name) -> None:
    from adoc_cvx.io import atomic

    events: list[tuple[str, int]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.fstat(fd).st_ino))
        real_fsync(fd)

    def replace(src, dst):
        events.append(("replace", os.stat(src).st_ino))
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    monkeypatch.setattr(atomic.os, "replace", replace)
    target = tmp_path / name
    save(target)
    file_inode = target.stat().st_ino  # os.replace keeps the temporary file's inode
    assert ("replace", file_inode) in events
    renamed_at = events.index(("replace", file_inode))
    assert ("fsync", file_inode) in events[:renamed_at]  # the content reached the disk first
    if os.name == "posix":  # then the directory entry
        assert ("fsync", tmp_path.stat().st_ino) in events[renamed_at + 1 :]
    assert os.listdir(tmp_path) == [name]


def test_plot_distances_draws_its_inputs() -> None:
    from adoc_cvx.viz import plot_distances

    robots = np.array([0.0, 0.5, 1.2, 1.9])
    fig = plot_distances(
        robots, dt=0.01, planned_steps=[1, 3], planned_km=[0.4, 1.5], oracle_km=1.0
    )
    lines = fig.axes[0].get_lines()
    np.testing.assert_allclose(lines[0].get_xdata(), [0.0, 0.01, 0.02, 0.03])
    np.testing.assert_allclose(lines[0].get_ydata(), robots)
    np.testing.assert_allclose(lines[1].get_xdata(), [0.01, 0.03])
    np.testing.assert_allclose(lines[1].get_ydata(), [0.4, 1.5])
    np.testing.assert_allclose(lines[2].get_ydata(), [1.0, 1.0])
    with pytest.raises(ValueError, match="equal length"):
        plot_distances(robots, dt=0.01, planned_steps=[1], planned_km=[0.4, 1.5])
