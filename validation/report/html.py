"""An HTML page from a Markdown report: a table of contents, the figures inline, tables
that sort by a click on a column's head (report.html, card.html).

Markdown is converted by Python-Markdown (its ``tables``, ``toc`` and ``attr_list``
extensions); the page adds a style sheet and one small script, written here because no
library ships a sortable table without a framework: a click on a column's head sorts the
rows by that column (numbers as numbers, "–" last), a second click reverses.
"""

from __future__ import annotations

import html

import markdown

__all__ = ["page"]

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 0; color: #1b1b1b; line-height: 1.45; }
nav { position: fixed; top: 0; left: 0; bottom: 0; width: 17rem; overflow-y: auto; padding: 1rem;
      background: #f4f5f7; border-right: 1px solid #ddd; font-size: 0.85rem; }
nav ul { padding-left: 1rem; margin: 0.2rem 0; } nav a { color: #234; text-decoration: none; }
main { margin-left: 19.5rem; padding: 1rem 2rem 4rem; max-width: 70rem; }
@media (max-width: 60rem) { nav { position: static; width: auto; } main { margin-left: 0; } }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.85rem; display: block; overflow-x: auto; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #eef1f5; cursor: pointer; user-select: none; white-space: nowrap; }
th[data-order="asc"]::after { content: " \\25B2"; } th[data-order="desc"]::after { content: " \\25BC"; }
tr:nth-child(even) td { background: #fafafa; }
img { max-width: 100%; height: auto; display: block; margin: 0.5rem 0; border: 1px solid #eee; }
code { background: #f1f1f1; padding: 0 0.2rem; border-radius: 3px; }
"""

# Sorts a table by the clicked column: numbers (the leading number of a cell, so "0.42 (3/3)"
# sorts as 0.42) before text, "–" and empty cells last; a second click reverses.
_SCRIPT = """
(function () {
  function key(cell) {
    var t = cell.textContent.trim();
    if (t === "" || t === "\\u2013") return [2, 0];
    var m = t.replace(/\\u2212/g, "-").match(/^[-+]?\\d*\\.?\\d+(e[-+]?\\d+)?/i);
    return m ? [0, parseFloat(m[0])] : [1, t.toLowerCase()];
  }
  function cmp(a, b) { return a[0] - b[0] || (a[1] < b[1] ? -1 : a[1] > b[1] ? 1 : 0); }
  document.querySelectorAll("table").forEach(function (table) {
    var body = table.tBodies[0];
    if (!body) return;
    table.querySelectorAll("th").forEach(function (th, col) {
      th.title = "sort by this column";
      th.addEventListener("click", function () {
        var desc = th.dataset.order === "asc";
        table.querySelectorAll("th").forEach(function (h) { delete h.dataset.order; });
        th.dataset.order = desc ? "desc" : "asc";
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (r, s) {
          var c = cmp(key(r.cells[col]), key(s.cells[col]));
          return desc ? -c : c;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
})();
"""


def page(text: str, *, title: str) -> str:
    """The HTML page of the Markdown ``text``: its headings as a table of contents at the
    side, its images inline (paths as the Markdown gives them, relative to the page)."""
    md = markdown.Markdown(extensions=["tables", "toc", "attr_list"], extension_configs={"toc": {"toc_depth": "2-3"}})
    body = md.convert(text)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
            f"<nav><strong>Contents</strong>\n{md.toc}</nav>\n<main>\n{body}\n</main>\n"
            f"<script>{_SCRIPT}</script>\n</body>\n</html>\n")
