"""The evaluation report: ``report.html`` with PNG plots and renders in
``report/`` (matplotlib, Agg backend: no GPU, no display; the ``report``
extra).

Plots (per target body):

* ``r_ab_<target>.png``: per held-out garment, bars of r_AB(result,
  standard) for the ``method`` row and the baselines, and the re-draped
  garment's r_AB (the paper's two columns side by side);
* ``delta_r_<target>.png``: distribution of the per-vertex |delta r|
  (Eq. 16 before the mean), all held-out garments together;
* ``penetration_<target>.png``: distribution of the signed distance of the
  result's vertices to the target body (negative = inside);
* ``variants.png``: the floor shortfall and the selection score of every variant on every target
  (the whole variant grid);
* ``render_<target>_<style>.png``: the standard garment on the standard
  body, the re-draped and the transferred garment on the target body,
  coloured by fold curvature r (Eq. 15), side by side as in the seed
  paper's Fig. 4 (:mod:`gst_filters.evaluation.render`).
"""

from __future__ import annotations

import html
import os
import re

import numpy as np

from gst_filters.evaluation.paper import paper_garment
from gst_filters.evaluation.references import DELTA_R_BINS, SIGNED_DISTANCE_BINS_MM
from gst_filters.evaluation.render import Scene, matplotlib_modules, render_panels
from gst_filters.evaluation.tables import markdown_text
from gst_filters.geometry.colormap import quality_to_rgba
from gst_filters.io.atomic import atomic_file, write_text

__all__ = ["write_report", "render_comparison", "markdown_to_html"]

_ROWS = ("method", "mean_only", "body_transform", "pushed_out", "noise_floor", "redraped")
_COLOURS = {
    "method": "#1f77b4",
    "mean_only": "#9467bd",
    "body_transform": "#ff7f0e",
    "pushed_out": "#7f7f7f",
    "noise_floor": "#bcbd22",
    "noise_floor_target": "#17becf",
    "redraped": "#2ca02c",
}


def _plt():
    return matplotlib_modules()[1]


def _save(fig, path):
    plt = _plt()
    try:
        with atomic_file(path, overwrite=True) as tmp:
            fig.savefig(tmp, format="png", dpi=100, facecolor="white")
    finally:
        plt.close(fig)
    return path


def _garment_bars(results: dict, target: str, rows, key: str):
    """A figure of grouped bars of ``key`` per held-out garment, one bar per
    row of ``rows`` present for ``target``; returns ``(fig, ax, x, val)``
    (``val`` maps (style, row) -> value)."""
    plt = _plt()
    rs = [r for r in results["rows"] if r["target"] == target]
    styles = results["styles"][target]
    present = [n for n in rows if any(r["method"] == n for r in rs)]
    val = {(r["style"], r["method"]): r[key] for r in rs}
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(styles) * len(present) / 3 + 3), 3.6))
    w = 0.8 / len(present)
    x = np.arange(len(styles))
    for i, n in enumerate(present):
        ax.bar(
            x + (i - (len(present) - 1) / 2) * w,
            [val.get((s, n), np.nan) for s in styles],
            w,
            label=n,
            color=_COLOURS[n],
        )
    ax.set_xticks(x, styles, rotation=60, ha="right", fontsize=7)
    return fig, ax, x, val


def plot_r_ab(path, results: dict, target: str) -> str:
    """Grouped bars of r_AB per garment and row."""
    fig, ax, _, _ = _garment_bars(results, target, _ROWS, "r_ab")
    ax.set_ylabel("r_AB vs standard garment")
    ax.set_title(
        f"{results['standard_body']} -> {target}: style change per held-out garment "
        "(lower = closer to the standard's style)",
        fontsize=9,
    )
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return _save(fig, path)


def plot_distance(path, results: dict, target: str) -> str:
    """Per garment the mean point-to-surface distance to the re-drape of
    ``method``, of the pushed-out garment and (where the dataset has it) of
    the re-drape from a perturbed start on the target body, with the
    distance floor (half the pushed-out distance, at most 10 mm) marked."""
    fig, ax, x, val = _garment_bars(results, target, ("method", "pushed_out", "noise_floor_target"), "surface_mean")
    floor = [min(10.0, 0.5 * val.get((s, "pushed_out"), np.nan)) for s in results["styles"][target]]
    ax.scatter(x, floor, marker="_", s=220, color="k", linewidths=1.6, zorder=3, label="distance floor")
    ax.set_ylabel("mean distance to the re-drape (mm)")
    ax.set_title(
        f"{results['standard_body']} -> {target}: fit per held-out garment "
        "(the floor: at most half the pushed-out garment's)",
        fontsize=9,
    )
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    return _save(fig, path)


def _hist_plot(path, results, target, key, bins, xlabel, title, rows=_ROWS, xlim=None):
    plt = _plt()
    dist = results["distributions"][target]
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    b = np.asarray(bins, dtype=np.float64)
    inner = b.copy()
    finite = np.isfinite(inner) & (np.abs(inner) < 1e8)
    # open-ended outer bins are drawn one bin wide
    step = np.median(np.diff(inner[finite])) if finite.sum() > 1 else 1.0
    if not finite[0]:
        inner[0] = inner[1] - step
    if abs(inner[0]) >= 1e8:
        inner[0] = inner[1] - step
    if abs(inner[-1]) >= 1e8 or inner[-1] - inner[-2] > 2 * step:
        inner[-1] = inner[-2] + step
    for n in rows:
        if n not in dist:
            continue
        c = np.asarray(dist[n][key], dtype=np.float64)
        tot = c.sum()
        if tot == 0:
            continue
        ax.stairs(c / tot, inner, label=n, color=_COLOURS.get(n), linewidth=1.4)
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of vertices")
    ax.set_title(title, fontsize=9)
    if xlim:
        ax.set_xlim(*xlim)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def plot_variants(path, results: dict) -> str:
    """The selection criteria of every variant on every target: the floor
    shortfall (the choice) and the score (its tie-break)."""
    plt = _plt()
    names = [v["name"] for v in results["variants"]]
    targets = results["targets"]
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 0.28 * len(names) + 1.6), sharey=True)
    y = np.arange(len(names))
    h = 0.8 / len(targets)
    for ax, key, label, line in (
        (axes[0], "shortfall", "floor shortfall (0: every floor met; garments within reach)", None),
        (axes[1], "score", "score = surface / surface(pushed_out) + r_AB / r_AB(re-draped); floors: <= 1", 1.0),
    ):
        for i, t in enumerate(targets):
            v = [results["summary"][t][n].get(key, np.nan) for n in names]
            ax.barh(y + (i - (len(targets) - 1) / 2) * h, v, h, label=t)
        if line is not None:
            ax.axvline(line, color="k", lw=0.8, ls=":")
        ax.set_xlabel(label, fontsize=7)
    axes[0].set_yticks(y, names, fontsize=7)
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7)
    fig.suptitle(f"variants (chosen on {results['selection']['body']}: {results['selection']['chosen']})", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def render_comparison(path, ev, target: str, style: str) -> str:
    """Fig. 4-style render: standard / re-draped / transferred, coloured by r."""
    ds = ev.dataset
    std = ds.standard_body
    Vs, Fb = ds.bodies[std]
    Vt = ds.bodies[target][0]
    VA, F = ds.garments[style][std]
    VB = ds.garments[style][target][0]
    X = ev.meshes[(target, style)]["method"].astype(np.float64)
    c = ev.fold_curvature[(target, style)]
    rs = [c["standard"], c["redraped"], c["method"]]
    lo = float(min(np.percentile(np.concatenate(rs), 1.0), 0.95))
    lo = min(lo, 0.999)
    rng = (lo, 1.0)
    grey = (0.82, 0.80, 0.78, 1.0)
    row = {r["method"]: r for r in ev.results["rows"] if r["target"] == target and r["style"] == style}
    panels = [
        (f"standard on {std}", Scene().add(Vs, Fb, grey, depth_bias=0.02).add(VA, F, quality_to_rgba(rs[0], rng))),
        (
            f"re-draped on {target}\nr_AB {row['redraped']['r_ab']:.4f}",
            Scene().add(Vt, Fb, grey, depth_bias=0.02).add(VB, F, quality_to_rgba(rs[1], rng)),
        ),
        (
            f"transferred on {target}\nr_AB {row['method']['r_ab']:.4f}, "
            f"{row['method']['surface_mean']:.1f} mm to re-draped",
            Scene().add(Vt, Fb, grey, depth_bias=0.02).add(X, F, quality_to_rgba(rs[2], rng)),
        ),
    ]
    return render_panels(path, panels, title=f"{style}: {std} -> {target}", colorbar=("fold curvature r (Eq. 15)", rng))


def markdown_to_html(md: str) -> str:
    """The subset of Markdown that :func:`gst_filters.evaluation.tables.markdown_text`
    writes (headings, paragraphs, pipe tables, `code`, **bold**, *em*) as HTML."""

    def inline(s):
        s = html.escape(s)
        s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
        s = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", s)
        s = re.sub(r"\*([^*]+)\*", r"<i>\1</i>", s)
        return s

    out: list[str] = []
    table: list[str] = []

    def flush():
        if not table:
            return
        cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in table]
        body = [r for i, r in enumerate(cells) if i != 1]
        out.append("<table>")
        for i, r in enumerate(body):
            tag = "th" if i == 0 else "td"
            cls = lambda c: ' class="fail"' if "FAIL" in c else ""  # noqa: E731
            out.append("<tr>" + "".join(f"<{tag}{cls(c)}>{inline(c)}</{tag}>" for c in r) + "</tr>")
        out.append("</table>")
        table.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush()
        m = re.match(r"(#+) (.*)", line)
        if m:
            k = min(len(m.group(1)) + 0, 4)
            out.append(f"<h{k}>{inline(m.group(2))}</h{k}>")
        elif line.strip():
            out.append(f"<p>{inline(line)}</p>")
    flush()
    return "\n".join(out)


_CSS = """body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0}td,th{border:1px solid #ccc;
padding:2px 6px;text-align:right}td:first-child,th:first-child{text-align:left}
td.fail{color:#b00;font-weight:bold}img{max-width:100%}code{background:#f4f4f4}"""


def _pick_renders(ev, target: str, n: int) -> list[str]:
    """The garments rendered for a target: the paper's types first, then by name."""
    styles = ev.results["styles"][target]
    typ = {r["style"]: r["type"] for r in ev.results["rows"] if r["target"] == target}
    first = [s for s in styles if paper_garment(typ.get(s))]
    rest = [s for s in styles if s not in first]
    return (first + rest)[: max(int(n), 0)]


def write_report(folder, ev, *, renders: int = 3, log=None) -> str:
    """Write ``report.html`` and ``report/*.png`` into ``folder``; return the
    HTML path."""
    log = log or (lambda m: None)
    res = ev.results
    d = os.path.join(folder, "report")
    os.makedirs(d, exist_ok=True)
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>gst evaluation</title>"
        f"<style>{_CSS}</style></head><body>"
    ]
    figs = []
    plot_variants(os.path.join(d, "variants.png"), res)
    figs.append(("Variants", ["variants.png"]))
    for t in res["targets"]:
        names = []
        plot_r_ab(os.path.join(d, f"r_ab_{t}.png"), res, t)
        names.append(f"r_ab_{t}.png")
        plot_distance(os.path.join(d, f"distance_{t}.png"), res, t)
        names.append(f"distance_{t}.png")
        _hist_plot(
            os.path.join(d, f"delta_r_{t}.png"),
            res,
            t,
            "delta_r",
            DELTA_R_BINS,
            "|delta r| per vertex (vs standard garment)",
            f"{t}: distribution of the per-vertex style change",
            xlim=(0, 1.05),
        )
        names.append(f"delta_r_{t}.png")
        _hist_plot(
            os.path.join(d, f"penetration_{t}.png"),
            res,
            t,
            "signed_distance",
            SIGNED_DISTANCE_BINS_MM,
            "signed distance to the target body (mm; < 0 inside)",
            f"{t}: garment-body distance of the vertices",
            rows=("method", "body_transform", "pushed_out", "redraped"),
        )
        names.append(f"penetration_{t}.png")
        for s in _pick_renders(ev, t, renders):
            fn = f"render_{t}_{s}.png"
            render_comparison(os.path.join(d, fn), ev, t, s)
            names.append(fn)
            log(f"rendered {fn}")
        figs.append((f"{res['standard_body']} -> {t}", names))
    parts.append(markdown_to_html(markdown_text(res)))
    parts.append("<h2>Figures</h2>")
    for title, names in figs:
        parts.append(f"<h3>{html.escape(title)}</h3>")
        for n in names:
            parts.append(f"<p><img src='report/{html.escape(n)}' alt='{html.escape(n)}'></p>")
    parts.append(
        "<p>Times (wall clock) are in <a href='times.md'>times.md</a>; every number "
        "per garment and row in <a href='results.csv'>results.csv</a> and "
        "<a href='results.json'>results.json</a>.</p></body></html>"
    )
    path = os.path.join(folder, "report.html")
    write_text(path, "\n".join(parts) + "\n", overwrite=True)
    return path
