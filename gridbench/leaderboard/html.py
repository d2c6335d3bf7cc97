"""index.html: one static, self-contained page (nothing fetched from a network; a Content
Security Policy allows only its own script): the tables of :mod:`gridbench.leaderboard.tables`,
sortable by a click on a header, and the plots inline. Every text from a suite, a plugin or the
database is escaped, its control and bidi characters shown as visible escapes
(``safe_text.printable``), and isolated in ``<bdi>`` so that a right-to-left name never turns
the text around it."""

from __future__ import annotations

import base64
import hashlib
import html

from gridbench.leaderboard.model import Leaderboard
from gridbench.leaderboard.tables import (
    GENERALISATION_HEADING,
    GENERALISATION_NOTE,
    INTERVALS_SUMMARY,
    INTRO,
    METHODS_SUMMARY,
    NO_ENTRIES,
    NODES_NOTE,
    NOT_APPLICABLE_HEADING,
    NOT_APPLICABLE_NOTE,
    OVERVIEW_ALT,
    OVERVIEW_NOTE,
    SEARCH_NOTE,
    UNTRAINED_NOTE,
    Table,
    comparison_table,
    generalisation_table,
    headline,
    intervals_table,
    moves_text,
    nodes_table,
    not_applicable_table,
    overview_table,
    planners_text,
    provenance_table,
    ranking_notes,
    ranking_table,
    scenarios_text,
    search_table,
    timing_note,
    timing_text,
    untrained_table,
)
from gridbench.safe_text import printable

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5rem;color:#222;max-width:110rem}
table{border-collapse:collapse;margin:.5rem 0 1.5rem;font-size:.85rem}
th,td{border:1px solid #ccc;padding:.25rem .5rem;text-align:left;vertical-align:top}
th{background:#f3f3f3;cursor:pointer;user-select:none}
td.best{font-weight:600;background:#e8f4e8}
p.headline{font-weight:600;max-width:80rem}
summary{cursor:pointer;margin:.25rem 0}
th[aria-sort=ascending]::after{content:" \\25B2"}th[aria-sort=descending]::after{content:" \\25BC"}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
div.scroll{overflow-x:auto}
img{max-width:100%;display:block;margin:.5rem 0}p.note{max-width:60rem}
"""

# Sorting: a click on a header sorts by that column (numbers by data-value), a second click
# reverses; rows are moved, never rebuilt from text, so no cell is ever parsed as HTML.
_JS = """
(function () {
  "use strict";
  function key(cell, numeric) {
    if (!numeric) { return cell.textContent.toLowerCase(); }
    var v = cell.getAttribute("data-value");
    var x = v === null ? NaN : parseFloat(v);
    return isNaN(x) ? null : x;
  }
  function sortBy(table, th, index) {
    var numeric = th.getAttribute("data-type") === "num";
    var ascending = th.getAttribute("aria-sort") !== "ascending";
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = key(a.cells[index], numeric), y = key(b.cells[index], numeric);
      if (x === y) { return 0; }
      if (x === null) { return 1; }
      if (y === null) { return -1; }
      return (x < y ? -1 : 1) * (ascending ? 1 : -1);
    });
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (h) {
      h.removeAttribute("aria-sort");
    });
    th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
    rows.forEach(function (r) { body.appendChild(r); });
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, index) {
      th.addEventListener("click", function () { sortBy(table, th, index); });
      th.addEventListener("keydown", function (ev) {
        if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); sortBy(table, th, index); }
      });
    });
  });
})();
"""


def _attr(text: object) -> str:
    """Text from an input, in an attribute value."""
    return html.escape(printable(text))


def _text(text: object) -> str:
    """Text from an input, in an element: escaped and isolated."""
    return f"<bdi>{html.escape(printable(text))}</bdi>"


def render_html(board: Leaderboard) -> str:
    """index.html: every section's tables and plots."""
    h = html.escape
    script_hash = base64.b64encode(hashlib.sha256(_JS.encode()).digest()).decode()
    csp = (
        "default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
        f"script-src 'sha256-{script_hash}'"
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{h(csp)}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>gridbench leaderboard</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>gridbench leaderboard</h1>",
        f'<p class="note">Written by <code>gridbench leaderboard</code> from '
        f"<code>{_text(board.db_name)}</code>. Click a column header to sort by it.</p>",
    ]
    if board.sections:
        parts += [
            "<h2>Overview</h2>",
            f'<p class="note">{h(OVERVIEW_NOTE)}</p>',
            html_table(overview_table(board), "overview"),
        ]
        if board.overview_plot is not None:
            parts.append(_img(board.overview_plot, OVERVIEW_ALT))
    if board.generalisation:
        parts += [
            f"<h2>{h(GENERALISATION_HEADING)}</h2>",
            f'<p class="note">{h(GENERALISATION_NOTE)}</p>',
            html_table(generalisation_table(board), "generalisation"),
        ]
    parts += [
        f"<details><summary>{h(METHODS_SUMMARY)}</summary>",
        f'<p class="note">{h(INTRO.format(n_boot=board.n_boot, seed=board.seed))}</p></details>',
    ]
    if not board.sections:
        parts.append("<p>The database holds no results yet.</p>")
    else:
        links = "".join(
            f'<li><a href="#s{k}">{_text(s.title)}</a></li>' for k, s in enumerate(board.sections)
        )
        parts.append(f"<nav><ul>{links}</ul></nav>")
    for k, s in enumerate(board.sections):
        parts += [
            f'<section id="s{k}" data-suite="{_attr(s.suite)}">',
            f"<h2>{_text(s.title)}</h2>",
        ]
        if s.entries:
            parts.append(f'<p class="headline">{headline(s, _text)}</p>')
        parts += [
            f"<p><code>{_text(s.suite_path)}</code> · hash {_text(s.suite_hash)} · seed {s.seed} · "
            f"{h(moves_text(s))} · {h(scenarios_text(s))} · {h(planners_text(s))} · "
            f"{h(timing_text(s))}</p>",
            "<h3>Ranking</h3>",
        ]
        if s.entries:
            note = timing_note(s)
            parts += [
                html_table(ranking_table(s), f"ranking-{k}"),
                *([f'<p class="note timing">{h(note)}</p>'] if note else []),
                *(f'<p class="note">{h(note)}</p>' for note in ranking_notes(s)),
                f"<details><summary>{h(INTERVALS_SUMMARY)}</summary>",
                html_table(intervals_table(s), f"intervals-{k}"),
                "</details>",
            ]
        else:
            parts.append(f"<p>{h(NO_ENTRIES)}</p>")
        if s.untrained:
            parts += [
                "<h3>Not trained for this suite</h3>",
                f'<p class="note">{h(UNTRAINED_NOTE)}</p>',
                html_table(untrained_table(s), f"untrained-{k}"),
            ]
        if s.not_applicable:
            parts += [
                f"<h3>{h(NOT_APPLICABLE_HEADING)}</h3>",
                f'<p class="note">{h(NOT_APPLICABLE_NOTE)}</p>',
                html_table(not_applicable_table(s), f"not-applicable-{k}"),
            ]
        if s.search is not None:
            note = SEARCH_NOTE.format(reference=s.search.reference)
            parts += [
                "<h3>Search efficiency</h3>",
                f'<p class="note">{_text(note)}</p>',
                html_table(search_table(s), f"search-{k}"),
            ]
        if s.comparisons:
            pairs = len(s.comparisons) // 3
            parts += [
                "<h3>Paired comparisons</h3>",
                # Open unless long: 10 planners make 45 pairs.
                f"<details{' open' if pairs <= 10 else ''}><summary>{pairs} pairs × success, "
                "accuracy, time</summary>",
                html_table(comparison_table(s.comparisons), f"pairs-{k}"),
                "</details>",
            ]
        if s.plots:
            parts.append("<h3>Plots</h3>")
        for name, svg in s.plots.items():
            parts.append(_img(svg, f"{s.title}: {name}"))
        parts += [
            "<details><summary>Provenance</summary>",
            html_table(provenance_table(s), f"provenance-{k}"),
        ]
        if s.timing is not None and s.timing.nodes:
            parts += [
                f'<p class="note">{h(NODES_NOTE)}</p>',
                html_table(nodes_table(s), f"nodes-{k}"),
            ]
        parts.append("</details></section>")
    parts += [f"<script>{_JS}</script>", "</body></html>", ""]
    return "\n".join(parts)


def _img(svg: bytes, alt: str) -> str:
    """A plot inline (the page fetches nothing)."""
    data = base64.b64encode(svg).decode()
    return f'<img alt="{_attr(alt)}" src="data:image/svg+xml;base64,{data}">'


def html_table(table: Table, table_id: str) -> str:
    """A sortable table; numeric cells carry the value they sort by."""
    h = html.escape
    # A header may name a suite (the overview's columns): escaped as input text is.
    head = "".join(
        f'<th scope="col" data-type="{"num" if n else "text"}" tabindex="0">{_attr(t)}</th>'
        for t, n in zip(table.headers, table.numeric, strict=True)
    )
    body = []
    for row in table.rows:
        cells = []
        for c, n in zip(row, table.numeric, strict=True):
            value = "" if not n or c.value is None else f' data-value="{h(repr(float(c.value)))}"'
            kind = " ".join(k for k, on in (("num", n), ("best", c.best)) if on)
            kind = f' class="{kind}"' if kind else ""
            cells.append(f"<td{value}{kind}>{_text(c.text) if c.escape else h(c.text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return (
        f'<div class="scroll"><table class="sortable {h(table.name)}" id="{h(table_id)}">'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div>"
    )
