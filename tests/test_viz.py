"""Figures (vpbo.viz): new axes, saving, track and raceline plots."""

from __future__ import annotations

import matplotlib
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vpbo.errors import ConfigError
from vpbo.raceline import compute_raceline
from vpbo.track import load_track
from vpbo.viz.figure import axes_for, image_format, new_figure, save_figure


@pytest.fixture(autouse=True)
def _agg_figures():
    """Draw with the Agg backend and close the pyplot figures a test made."""
    matplotlib.use("Agg")
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def test_axes_for_returns_given_axes_or_a_standalone_figure() -> None:
    import matplotlib.pyplot as plt

    ax = Figure().add_subplot()
    assert axes_for(ax) is ax
    before = set(plt.get_fignums())
    new = axes_for(None, (3.0, 2.0))
    assert isinstance(new, Axes) and set(plt.get_fignums()) == before
    assert tuple(new.figure.get_size_inches()) == (3.0, 2.0)
    assert new.figure.get_layout_engine() is not None
    shown = axes_for(None, (3.0, 2.0), pyplot=True)
    assert set(plt.get_fignums()) - before == {shown.figure.number}
    assert tuple(new_figure().get_size_inches()) == (7.0, 5.0)


def test_image_format_and_save_figure(tmp_path) -> None:
    assert image_format("a/b.PNG") == "png"
    with pytest.raises(ConfigError, match="unknown image type"):
        image_format("x.nope")
    fig = new_figure((2.0, 2.0))
    fig.add_subplot().plot([0, 1], [0, 1])
    save_figure(fig, tmp_path / "sub" / "f.png")
    assert (tmp_path / "sub" / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_functions_return_axes(tmp_path) -> None:
    from matplotlib.axes import Axes

    from vpbo.viz.track import plot_raceline, plot_speed_profile, save_raceline_figure

    track = load_track("oval")
    line = compute_raceline(track, kind="centerline")
    assert isinstance(plot_raceline(line, track), Axes)
    ax = plot_speed_profile(line)
    assert isinstance(ax, Axes)
    assert plot_speed_profile(line, ax) is ax
    path = tmp_path / "fig.svg"
    save_raceline_figure(line, track, path)
    assert path.read_text(encoding="utf-8").lstrip().startswith("<?xml")
