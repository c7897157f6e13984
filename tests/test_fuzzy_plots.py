"""The fuzzy system's pictures, rendered off-screen (Agg) and checked."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from fuzzy import TouchabilitySystem
from reports import figures_fuzzy


@pytest.fixture(scope="module")
def fis():
    return TouchabilitySystem.default()


@pytest.mark.parametrize("variable, terms", [("size", 3), ("distance", 3), ("orientation", 6), ("sv", 3),
                                              ("tindex", 7)])
def test_membership_plot_has_one_line_per_term(fis, variable, terms):
    fig = figures_fuzzy.membership_figure(fis, variable)
    ax = fig.axes[0]
    assert len(ax.get_lines()) == terms
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(
        (fis.spec.output if variable == "tindex" else fis.spec.input(variable)).term_names)
    assert ax.get_ylabel() == "membership"
    for line in ax.get_lines():
        y = line.get_ydata()
        assert y.min() >= 0 and y.max() <= 1 and y.max() > 0.9
    plt.close(fig)


def test_surface_is_the_evaluator(fis):
    fig = figures_fuzzy.surface_figure(fis, "distance", "sv", n=21)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "distance (cm)" and ax.get_ylabel() == "science value"
    assert len(ax.collections) == 1
    plt.close(fig)


def test_rule_firing_view(fis):
    example = {"size": 300.0, "distance": 161.0, "orientation": -17.0, "sv": 105.0}
    fig = figures_fuzzy.rule_firing_figure(fis, example)
    top, bottom = fig.axes
    fired = len(top.patches)
    assert 1 <= fired <= 18          # at most 2 sets per input fire: 16 general rules + the 2 specific ones
    assert "of 74" in top.get_title()
    centroid = [line for line in bottom.get_lines() if "centroid" in str(line.get_label())]
    assert len(centroid) == 1
    t = float(fis.evaluate(*example.values()))
    assert centroid[0].get_xdata()[0] == pytest.approx(t)
    plt.close(fig)


def test_plot_all_writes_pngs(fis, tmp_path):
    from reports.cli import main

    assert main(["fis", "plot", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["mf_size.png", "mf_distance.png", "mf_orientation.png", "mf_sv.png", "mf_tindex.png",
                            "surface_size_sv.png", "surface_distance_sv.png", "surface_orientation_distance.png",
                            "surface_size_distance.png", "rule_firing.png"])
    for p in tmp_path.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
        img = plt.imread(p)
        assert img.shape[0] > 300 and np.std(img) > 0.05     # not a blank canvas
