"""The evaluation's tables: the paper-shaped Table 1 rows of ``results.json``,
``results.csv``, ``table.md`` and ``times.md``."""

from __future__ import annotations

import csv
import io

from gst_filters.evaluation.paper import paper_garment
from gst_filters.evaluation.references import rounded
from gst_filters.evaluation.scoring import FIT_COLUMNS

__all__ = ["CSV_COLUMNS", "table1_rows", "csv_text", "markdown_text", "times_markdown"]

#: the per-garment metrics of a row, in the order of the tables
METRIC_COLUMNS = (
    "r_ab",
    "r_ab_redraped",
    "r_ab_vs_redraped",
    "inside_0mm",
    "inside_1mm",
    "inside_2mm",
    "inside_5mm",
    "min_signed_distance",
    "vertex_mean",
    "vertex_p95",
    "surface_mean",
    "surface_p95",
)
CSV_COLUMNS = (
    "target",
    "style",
    "type",
    "method",
    "vertices",
    "faces",
    "body_faces",
    *METRIC_COLUMNS,
    "components",
    "pre_collision_inside_1mm",
    *FIT_COLUMNS,
)
#: the fit-measure columns of ``table.md`` (means over the garments that have them)
_FIT_TABLE = (
    ("ease_error", "ease vs re-drape (mm)"),
    ("ease_error_standard", "ease vs standard (mm)"),
    ("hem_knee_error", "hem-knee vs re-drape (cm)"),
    ("hem_knee_error_standard", "hem-knee vs standard (cm)"),
    ("sleeve_elbow_error", "sleeve-elbow vs re-drape (cm)"),
    ("sleeve_elbow_error_standard", "sleeve-elbow vs standard (cm)"),
    ("neckline_error", "neckline vs re-drape (cm)"),
    ("neckline_error_standard", "neckline vs standard (cm)"),
)


def table1_rows(rows: list[dict]) -> list[dict]:
    """Rows shaped like the seed paper's Table 1 (the ``method`` row per
    garment of one target; ``rows``: that target's rows)."""
    push = {r["style"]: r for r in rows if r["method"] == "pushed_out"}
    noise = {r["style"]: r for r in rows if r["method"] == "noise_floor_target"}
    out = []
    for r in rows:
        if r["method"] != "method":
            continue
        nz = noise.get(r["style"])
        out.append(
            {
                "garment": r["style"],
                "type": r["type"],
                "vertices": r["vertices"],
                "faces": r["faces"],
                "body_faces": r["body_faces"],
                "r_ab": r["r_ab"],
                "r_ab_redraped": r["r_ab_redraped"],
                "ratio": rounded(r["r_ab"] / r["r_ab_redraped"]) if r["r_ab_redraped"] > 0 else None,
                "inside_1mm": r["inside_1mm"],
                "surface_mean": r["surface_mean"],
                "surface_p95": r["surface_p95"],
                "vertex_mean": r["vertex_mean"],
                "pushed_out_surface_mean": push[r["style"]]["surface_mean"],
                "noise_target_surface_mean": None if nz is None else nz["surface_mean"],
                "paper": paper_garment(r["type"]),
            }
        )
    return out


def _fmt(v, nd=4):
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    return f"{v:.{nd}f}"


def csv_text(results: dict) -> str:
    """One line per (target, style, row), columns :data:`CSV_COLUMNS`; lengths in mm."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in results["rows"]:
        w.writerow(["" if r.get(c) is None else r.get(c) for c in CSV_COLUMNS])
    return buf.getvalue()


def _header(results: dict) -> list[str]:
    sel = results["selection"]
    return [
        "# Leave-one-out evaluation",
        "",
        f"Dataset `{results['dataset']}`, standard body `{results['standard_body']}`; "
        f"each style held out in turn, the model learned from the others.",
        "",
        f"`method` = variant **{sel['chosen']}**, chosen on the **{sel['body']}** body by "
        f"the {sel['criterion']} (lower is better; 0: every floor met).",
        *(
            [
                f"Within the tie margin ({sel['tie_margin']:.0%}) of its shortfall: "
                + ", ".join(f"{n} ({sel['shortfalls'][n]:.4f})" for n in sel["ties"])
                + "."
            ]
            if sel.get("ties")
            else []
        ),
        "",
        "Lengths in mm. r_AB is Eq. (16) of the seed paper: `ours` = r_AB(transferred, "
        "standard), `re-draped` = r_AB(re-draped, standard).",
        "",
    ]


def _table1(results: dict, t: str) -> list[str]:
    """The paper-shaped table of target ``t``, the paper's rows beside ours."""
    L = [
        "### Table 1 (the paper's shape, plus fit)",
        "",
        "| garment | vertices | faces | body faces | r_AB ours | r_AB re-draped | ratio | "
        "inside > 1 mm | surface mean | surface p95 | pushed-out surface mean | "
        "re-drape noise surface mean | vertex mean | floors (style/pen./dist.) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    fl = results["floors"][t]["garments"]
    for r in results["table1"][t]:
        f = fl[r["garment"]]
        ok = "/".join("pass" if f[k] else "FAIL" for k in ("style", "penetration", "distance"))
        if f.get("distance_reachable") is False:
            ok += " (out of reach)"
        L.append(
            f"| {r['garment']} | {_fmt(r['vertices'])} | {_fmt(r['faces'])} | "
            f"{_fmt(r['body_faces'])} | {_fmt(r['r_ab'])} | {_fmt(r['r_ab_redraped'])} | "
            f"{_fmt(r['ratio'], 2)} | {_fmt(r['inside_1mm'])} | {_fmt(r['surface_mean'], 2)} | "
            f"{_fmt(r['surface_p95'], 2)} | {_fmt(r['pushed_out_surface_mean'], 2)} | "
            f"{_fmt(r.get('noise_target_surface_mean'), 2)} | {_fmt(r['vertex_mean'], 2)} | {ok} |"
        )
        if r["paper"]:
            p = r["paper"]
            L.append(
                f"| *paper: {p['garment']}* | {_fmt(p['vertices'])} | {_fmt(p['faces'])} | "
                f"{_fmt(p['body_faces'])} | {_fmt(p['r_ab'])} | {_fmt(p['r_ab_redraped'])} | "
                f"{_fmt(p['r_ab'] / p['r_ab_redraped'], 2)} | | | | | | | |"
            )
    return L


def _floors_text(results: dict, t: str) -> list[str]:
    """The floors met on target ``t`` and, where known, how many are within reach."""
    fp = results["floors"][t]
    fl = fp["garments"]
    L = [
        "",
        f"Floors passed by `method` on {fp['of']} held-out garments: style "
        f"{fp['passed']['style']}, penetration {fp['passed']['penetration']}, distance "
        f"{fp['passed']['distance']}.",
        "",
    ]
    dr = fp.get("distance_reachable") or {}
    if dr.get("garments"):
        miss = sorted(g for g, v in fl.items() if v["distance_reachable"] is False)
        L += [
            f"The re-drape's own noise on this body (`noise_floor_target`, {dr['garments']} "
            f"garments): the distance floor is within its reach on {dr['reachable']}, and `method` "
            f"meets it on {dr['passed_where_reachable']} of those; on {len(miss)} a re-drape from "
            "a perturbed start is itself farther from the re-drape than the floor allows"
            + (f" ({', '.join(miss)})" if miss else "")
            + ".",
            "",
        ]
    return L


def _all_rows(results: dict, t: str) -> list[str]:
    """Every row's means over the held-out garments of target ``t``."""
    L = [
        "### All rows (means over the held-out garments; inside: totals)",
        "",
        "| row | r_AB ours | r_AB re-draped | r_AB vs re-draped | inside 0/1/2/5 mm | "
        "vertex mean | vertex p95 | surface mean | surface p95 | shortfall | score |",
        "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for n, d in results["summary"][t].items():
        ins = "/".join(str(d[f"inside_{k}mm"]) for k in (0, 1, 2, 5))
        L.append(
            f"| {n} | {_fmt(d['r_ab'])} | {_fmt(d['r_ab_redraped'])} | "
            f"{_fmt(d['r_ab_vs_redraped'])} | {ins} | {_fmt(d['vertex_mean'], 2)} | "
            f"{_fmt(d['vertex_p95'], 2)} | {_fmt(d['surface_mean'], 2)} | "
            f"{_fmt(d['surface_p95'], 2)} | {_fmt(d.get('shortfall'), 4)} | "
            f"{_fmt(d.get('score'), 3)} |"
        )
    return L + [""]


def _fit_rows(results: dict, t: str) -> list[str]:
    """Every row's fit-measure errors on target ``t`` (means over the held-out
    garments that have each), or nothing where no row has them."""
    rows = [r for r in results["rows"] if r["target"] == t and "ease_error" in r]
    if not rows:
        return []
    L = [
        "### Fit measures (|transferred - re-drape| and |transferred - standard|, means over the held-out garments)",
        "",
        "| row | " + " | ".join(h for _, h in _FIT_TABLE) + " |",
        "|---|" + "---:|" * len(_FIT_TABLE),
    ]
    for n in results["summary"][t]:
        rs = [r for r in rows if r["method"] == n]
        if not rs:
            continue
        means = []
        for c, _ in _FIT_TABLE:
            vals = [r[c] for r in rs if r.get(c) is not None]
            means.append(_fmt(float(sum(vals) / len(vals)) if vals else None, 2))
        L.append(f"| {n} | " + " | ".join(means) + " |")
    return L + [""]


def _paper_table(results: dict) -> list[str]:
    L = [
        "## The seed paper's Table 1 (standard -> apple body)",
        "",
        "| garment | vertices | faces | body faces | ours | re-draped | ratio |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for p in results["paper"]:
        L.append(
            f"| {p['garment']} | {_fmt(p['vertices'])} | {_fmt(p['faces'])} | "
            f"{_fmt(p['body_faces'])} | {_fmt(p['r_ab'])} | {_fmt(p['r_ab_redraped'])} | "
            f"{_fmt(p['r_ab'] / p['r_ab_redraped'], 2)} |"
        )
    matched = {r["paper"]["key"] for t in results["targets"] for r in results["table1"][t] if r["paper"]}
    if not matched:
        L += [
            "",
            "No style of this dataset has the type of one of the paper's three garments "
            "(tshirt, sleeved dress, gown), so no row is set beside them.",
        ]
    return L


def markdown_text(results: dict) -> str:
    """The tables of ``table.md``: per target the paper-shaped Table 1 with
    the fit columns and the floors, then the whole comparison (means over
    the held-out garments) and its fit measures, then the paper's own Table 1."""
    sel = results["selection"]
    L = _header(results)
    for t in results["targets"]:
        L += [f"## {results['standard_body']} -> {t}" + (" (selection body)" if t == sel["body"] else ""), ""]
        L += _table1(results, t) + _floors_text(results, t) + _all_rows(results, t) + _fit_rows(results, t)
    L += _paper_table(results)
    return "\n".join(L) + "\n"


def times_markdown(results: dict, times: dict) -> str:
    """Transfer vs re-drape time per garment (the wall-clock part, not deterministic)."""
    chosen = results["selection"]["chosen"]
    L = [
        "# Times (seconds, wall clock)",
        "",
        f"Transfer = correspondence + factorisation + solve + collision of one transfer by "
        f"`method` ({chosen}); re-drape from the dataset's `times.json` (`gst dataset build`) or its manifest "
        "(`drape.<body>.seconds` or `build_times`), n/a where neither has it.",
        "",
        "| target | garment | transfer | re-drape | speed-up |",
        "|---|---|---:|---:|---:|",
    ]
    for t in results["targets"]:
        for s in results["styles"][t]:
            tr = times["transfer"][f"{t}/{s}"]["method"]
            rd = times["redrape"][f"{t}/{s}"]
            L.append(f"| {t} | {s} | {tr:.3f} | {_fmt(rd, 1)} | {'n/a' if rd is None else f'{rd / tr:.0f}x'} |")
    return "\n".join(L) + "\n"
