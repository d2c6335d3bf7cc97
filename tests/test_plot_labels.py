"""Plot labels that matplotlib would leave out of a legend (an empty planner name in a damaged
database, a name starting with ``_``) are drawn anyway: an empty legend warns, and a damaged
database must still render (found by the stored-values fuzz of issue 40)."""

from __future__ import annotations

import warnings

from matplotlib.figure import Figure

from gridbench.leaderboard.plots import _plain


def test_labels_matplotlib_would_hide_are_kept():
    assert _plain("") == "(no name)"
    assert _plain("_private").strip() == "_private" and not _plain("_private").startswith("_")
    assert _plain("astar") == "astar"
    fig = Figure()
    ax = fig.subplots()
    for name in ("", "_x"):
        ax.plot([0, 1], [0, 1], label=_plain(name))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        legend = ax.legend()
    assert [t.get_text() for t in legend.get_texts()] == ["(no name)", " _x"]
