"""Figures: stand-alone Matplotlib figures; the user's backend is never changed."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from flexjoint import paper_preset, simulate
from flexjoint.plots import new_figure, plot_comparison, plot_trajectory, pyplot, trajectory_figure

SRC = str(Path(__file__).resolve().parents[1] / "src")


def test_plotting_keeps_the_users_backend(tmp_path: Path) -> None:
    """A user who chose the ``svg`` backend keeps it through every figure flexjoint draws."""
    script = textwrap.dedent(f"""
        import matplotlib
        matplotlib.use("svg")
        import matplotlib.pyplot as plt
        from pathlib import Path
        from flexjoint import paper_preset, simulate
        from flexjoint.plots import (plot_comparison, plot_membership, plot_rule_table, plot_trajectory,
                                     plot_convergence_curves, pyplot, save_figure)
        from flexjoint.fuzzy import E_DOMAIN, KP_RULES
        from flexjoint.tuning import default_space, run_study
        from flexjoint.tuning.convergence import plot_convergence
        out = Path({str(tmp_path)!r})
        tr = simulate(paper_preset("pd-pd"))
        n_open = len(plt.get_fignums())
        tr.plot()
        plot_trajectory(tr, out / "a", formats=("png", "svg"))
        plot_comparison([tr, tr], "x1", out / "b", ylabel="x1", title="t")
        plot_membership(E_DOMAIN, out / "c", xlabel="e", title="m")
        plot_rule_table(KP_RULES, out / "d", title="r")
        plot_convergence_curves({{"a": [3.0, 2.0, 1.0]}}, out / "e", title="c")
        fig, ax = pyplot().subplots(figsize=(3, 2))
        save_figure(fig, out / "f")
        plot_convergence(run_study(default_space("pd-pd"), tuner="random", budget=3), out / "g")
        print(matplotlib.get_backend(), len(plt.get_fignums()) - n_open)
    """)
    env = {**os.environ, "PYTHONPATH": SRC, "MPLBACKEND": ""}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    backend, new_pyplot_figures = proc.stdout.split()
    assert backend == "svg"
    assert new_pyplot_figures == "0"  # nothing registered with pyplot
    for name in ("a.png", "a.svg", "b.png", "c.png", "d.png", "e.png", "f.png", "g.png"):
        assert (tmp_path / name).stat().st_size > 0, name


def test_new_figure_is_not_a_pyplot_figure() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig, axes = new_figure(2, 1, figsize=(4, 3), layout="constrained")
    assert isinstance(fig.canvas, FigureCanvasAgg) and len(axes) == 2
    assert tuple(fig.get_size_inches()) == (4.0, 3.0)
    fig2, ax = pyplot().subplots(figsize=(2, 2), constrained_layout=True)
    assert fig2.get_layout_engine() is not None and ax.figure is fig2


def test_trajectory_figure_draws_the_trajectory_into_given_axes() -> None:
    tr = simulate(paper_preset("fuzzy-fuzzy"))
    fig, axes = new_figure(4, 1)
    assert trajectory_figure(tr, axes) is fig
    x1_line, ref_line = axes[0].get_lines()[:2]
    np.testing.assert_array_equal(x1_line.get_ydata(), tr.states[:, 0])
    np.testing.assert_array_equal(ref_line.get_xdata(), tr.t_control)
    np.testing.assert_array_equal(axes[2].get_lines()[0].get_ydata(), tr.signals["u"])
    with pytest.raises(Exception, match="4 axes"):
        trajectory_figure(tr, axes[:2])


def test_written_figures_are_png_and_svg(tmp_path: Path) -> None:
    tr = simulate(paper_preset("pd-pd"))
    paths = plot_trajectory(tr, tmp_path / "run", formats=("png", "svg"))
    assert [p.name for p in paths] == ["run.png", "run.svg"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in paths[1].read_bytes()[:400]
    again = plot_comparison([tr], "u", tmp_path / "cmp", ylabel="u", title="t", formats=("svg",))
    assert again[0].read_bytes() == plot_comparison([tr], "u", tmp_path / "cmp2", ylabel="u", title="t",
                                                    formats=("svg",))[0].read_bytes()
