"""``gst evaluate DATASET -o OUT``: leave-one-out evaluation, tables and report."""

from __future__ import annotations

import os

import click

from gst_filters.errors import BadParameterError
from gst_filters.evaluation.any_body import evaluate_any_body, write_any_body_evaluation
from gst_filters.evaluation.leave_one_out import evaluate_dataset
from gst_filters.evaluation.scoring import TIE_MARGIN
from gst_filters.evaluation.variants import QUICK_VARIANTS, parse_variant
from gst_filters.evaluation.write import check_output_folder, write_evaluation
from gst_filters.io.atomic import check_output_folder as atomic_check_output_folder
from gst_filters.transfer.params import LearnParams


@click.command("evaluate")
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option(
    "-o",
    "--output",
    "output",
    required=True,
    type=click.Path(),
    help="Output folder (created, or an earlier evaluation's; must not hold evaluation output unless --force).",
)
@click.option("--targets", default=None, help="Comma-separated target bodies (default: pear,apple where present).")
@click.option(
    "--variant",
    "variants",
    multiple=True,
    help="Variant to measure, MODE/CORRESPONDENCE/MASK[/x=N|/var=F|/anchor=F][/loose=F][/offset=F][/slope=F]"
    "[/style=F][/radius=F][/looseness=F][/neighbours=N][/mirror=0|1][/tune=0|1|2] (repeatable; "
    "default: the whole grid of docs/evaluation.md).",
)
@click.option(
    "--quick", is_flag=True, help=f"A small grid of {len(QUICK_VARIANTS)} variants instead of the whole grid."
)
@click.option(
    "--selection-body",
    default=None,
    help="Body on which the default variant ('method') is chosen, one of the targets "
    "[default: pear, or the first target where pear is none].",
)
@click.option(
    "--tie-margin",
    type=float,
    default=TIE_MARGIN,
    show_default=True,
    help="The library's default variant stays 'method' unless another variant's floor shortfall "
    "on the selection body is lower by more than this fraction of the default's (0: the "
    "lowest shortfall wins).",
)
@click.option(
    "--max-distance",
    type=float,
    default=LearnParams().max_distance,
    show_default=True,
    help="Coverage threshold (metres) of the masked variants.",
)
@click.option(
    "--renders", type=int, default=3, show_default=True, help="Garments rendered per target body in the report."
)
@click.option("--no-report", is_flag=True, help="Tables only: no report.html, plots or renders.")
@click.option(
    "--any-body",
    "any_body",
    is_flag=True,
    help="Leave-one-body-out of the model for any body instead: each body (--targets, default all but the "
    "standard) held out in turn (docs/evaluation.md).",
)
@click.option("--force", is_flag=True, help="Replace evaluation output already in OUT.")
def evaluate_cmd(
    dataset,
    output,
    targets,
    variants,
    quick,
    selection_body,
    tie_margin,
    max_distance,
    renders,
    no_report,
    any_body,
    force,
):
    """Leave-one-out evaluation of the dataset folder DATASET.

    Every style is held out in turn, learned from the others and transferred
    from the standard body to each target body; compared with its own drape
    there (the "re-draped" garment) beside baselines.  Writes table.md
    (the paper's Table 1 plus fit columns), results.csv, results.json (same
    bytes on every run), times.json/times.md, meshes/ and report.html.
    """
    if quick and variants:
        raise BadParameterError("give --quick or --variant, not both")
    if any_body:
        if quick or variants or selection_body:
            raise BadParameterError("--any-body takes neither --quick, --variant nor --selection-body")
        _any_body(dataset, output, targets, force)
        return
    if renders < 0:
        raise BadParameterError(f"--renders must be >= 0, got {renders}")
    if not (0.0 <= tie_margin < 1.0):
        raise BadParameterError(f"--tie-margin must be in [0, 1), got {tie_margin}")
    out = check_output_folder(output, force=force, inputs=[dataset])  # refused before the (long) evaluation
    vlist = [parse_variant(v) for v in variants] if variants else (QUICK_VARIANTS if quick else None)
    tlist = [t.strip() for t in targets.split(",") if t.strip()] if targets else None
    ev = evaluate_dataset(
        dataset,
        targets=tlist,
        variants=vlist,
        selection_body=selection_body,
        tie_margin=tie_margin,
        max_distance=max_distance,
        log=lambda m: click.echo(m, err=True),
    )
    write_evaluation(out, ev, force=force, report=not no_report, renders=renders, log=lambda m: click.echo(m, err=True))
    res = ev.results
    sel = res["selection"]
    ties = f"; within {sel['tie_margin']:.0%}: " + ", ".join(sel["ties"]) if sel["ties"] else ""
    click.echo(
        f"method = {sel['chosen']} (chosen on {sel['body']}, floor shortfall "
        f"{sel['shortfalls'][sel['chosen']]:.4f}{ties})"
    )
    for t in res["targets"]:
        m = res["summary"][t]["method"]
        p = res["summary"][t]["pushed_out"]
        fl = res["floors"][t]
        click.echo(
            f"{t}: {m['garments']} garments; r_AB {m['r_ab']:.4f} (re-draped "
            f"{m['r_ab_redraped']:.4f}); surface distance to re-draped {m['surface_mean']:.2f} mm "
            f"(pushed-out {p['surface_mean']:.2f} mm); {m['inside_1mm']} vertices > 1 mm inside; "
            f"floors passed style {fl['passed']['style']}/{fl['of']}, penetration "
            f"{fl['passed']['penetration']}/{fl['of']}, distance {fl['passed']['distance']}/{fl['of']}"
        )
        for r in res["table1"][t]:
            if r["paper"]:
                p = r["paper"]
                click.echo(
                    f"  {r['garment']}: r_AB ours {r['r_ab']:.4f}, re-draped "
                    f"{r['r_ab_redraped']:.4f} | paper ({p['garment']}, to apple): ours "
                    f"{p['r_ab']:.4f}, re-draped {p['r_ab_redraped']:.4f}"
                )
    click.echo(
        f"wrote {os.path.join(out, 'table.md')}" + ("" if no_report else f" and {os.path.join(out, 'report.html')}")
    )


def _any_body(dataset, output, targets, force) -> None:
    out = atomic_check_output_folder(output, kind="evaluation", inputs=[dataset], force=force, into=True)
    tlist = [t.strip() for t in targets.split(",") if t.strip()] if targets else None
    res = evaluate_any_body(dataset, bodies=tlist, log=lambda m: click.echo(m, err=True))
    write_any_body_evaluation(out, res, force=force, inputs=[dataset])
    sel = res["selection"]
    click.echo(f"weights: {sel['chosen']} (chosen on {', '.join(sel['bodies'])})")
    for b, f in sorted(res["floors"].items()):
        per = res["summary"][b]
        a = per.get("any_body_rest_lengths", per["any_body"])  # (the row the floors read)
        passed = ", ".join(k for k, v in f["passed"].items() if v) or "none"
        click.echo(
            f"{b}: surface distance {a['surface_mean']:.2f} mm ({f['distance_vs_noise']} x noise floor, "
            f"{f['distance_vs_body']} x mode body); r_AB {a['r_ab']:.4f}; floors passed: {passed}"
        )
    click.echo(f"wrote {os.path.join(out, 'table.md')}")


COMMANDS = [evaluate_cmd]
