"""Make the sample project ``own_body``: garments designed on the standard
body, transferred to a customer's own body given as a scan.

    .venv/bin/python scripts/make_own_body_project.py DATASET -o FOLDER [--force]

The committed project is made from the body-family dataset, beside it in
``sample_projects/`` (``scripts/regenerate_samples`` runs this):

    .venv/bin/python scripts/make_own_body_project.py sample_projects/family_dataset -o sample_projects --force

Making the scan needs the ``body`` extra (the Anny model); replaying the
project does not.  ``FOLDER/own_body/`` holds

* ``1_scan.ply``: the customer's scan.  The customer is no body of the
  family: :data:`CUSTOMER`'s measurements, made with the Anny model
  (:func:`gst_filters.io.bodies.made_body`), re-meshed to another topology
  (pymeshlab's isotropic re-meshing, about 15,300 vertices), with four
  holes and two stray pieces
  (:func:`gst_filters.bodies.synthetic_scan.make_scan`), in millimetres and
  y up, as a scanner writes it;
* ``project.mlp`` with the layers 0 standard body, 1 the scan, 2 a T-shirt
  and 3 a dress on the standard body (the dataset's drapes of
  :data:`STYLES`), as binary PLY beside it; the scan has its own topology,
  as layers of a MeshLab project may;
* ``transfer.mlx``: fit the family's topology to the scan (layer 4, the
  fitted body), learn the model for any body from the dataset with the two
  garments left out (``AnyBody``, ``ExcludeStyles``: the garments are new to
  the model), transfer the T-shirt and the dress to the fitted body (layers
  5, 6) and measure each one's ease and proportions on it against the
  design on the standard body (vertex quality: the ease difference);
* ``expected.json`` and ``README.md``: the key numbers of replaying the
  script (``gst run``), which the tests replay and compare.

The script names the dataset by a path relative to the script's folder
(the DATASET argument relative to FOLDER/own_body: ``../dataset``,
``../family_dataset``); the model it learns (``model_any_body.npz``, a
relative RichSaveFile) is written into the run's output folder.  The
project is written atomically (built beside itself, replayed there, then
renamed into place) with the marker of a project folder.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import textwrap

import numpy as np

from gst_filters.bodies.fit_measures import PROPORTION_KEYS, REGIONS
from gst_filters.bodies.measure import mesh_topology
from gst_filters.bodies.synthetic_scan import make_scan
from gst_filters.dataset.read import read_dataset
from gst_filters.errors import BadDatasetError, BadFileError, GSTError
from gst_filters.io.atomic import check_output_folder, dump_json, staging_folder, write_text
from gst_filters.io.mesh import write_mesh
from gst_filters.registry import get_filter
from runner.engine import run_script_to_folder
from runner.mlp import ProjectLayer, project_text
from runner.mlx import FilterScript, filter_to_mlx, write_script

__all__ = [
    "CUSTOMER",
    "STYLES",
    "PROJECT",
    "customer_scan",
    "project_script",
    "expected_numbers",
    "build_own_body_project",
]

#: the customer's measurements (cm): between the family's bodies, none of them
CUSTOMER = {"height": 163, "bust": 95, "waist": 84, "hip": 110}
#: the garments designed on the standard body: a T-shirt and a dress
STYLES = ("tshirt_semi", "dress_shift")
#: the project's folder name
PROJECT = "own_body"
#: the scan's edge length (metres) of the isotropic re-meshing: about 15,300 vertices
SCAN_EDGE = 0.0115
#: the model file the script saves into the run's output folder
MODEL = "model_any_body.npz"
#: the layer labels of the project
SCAN_LABEL, FITTED_LABEL = "scan", "fitted_body"


def customer_scan():
    """The customer's scan: ``(V (mm, y up), F, facts)``; ``facts`` holds
    the made body's measurements (cm) and :func:`make_scan`'s facts.  Needs
    the ``body`` extra."""
    import pymeshlab

    from gst_filters.io.bodies import made_body

    fit, _ = made_body(CUSTOMER)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=np.ascontiguousarray(fit["V"], dtype=np.float64),
            face_matrix=np.ascontiguousarray(fit["F"], dtype=np.int32),
        )
    )
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(SCAN_EDGE), iterations=3)
    m = ms.current_mesh()
    Vr, Fr = np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)
    V, F, facts = make_scan(Vr, Fr, units="mm", up="y")
    made = {k: round(float(fit["measurements"][k]), 2) for k in ("height", "bust", "waist", "hip")}
    # the holes may cut small islands off the body: pieces a scan has too
    pieces = int(mesh_topology(V, F)["components"])
    return (
        V,
        F,
        {
            **facts,
            "made_measurements_cm": made,
            "vertices": int(V.shape[0]),
            "faces": int(F.shape[0]),
            "pieces": pieces,
        },
    )


def project_script(*, dataset_rel: str, styles=STYLES) -> FilterScript:
    """The project's filter script: fit, learn for any body, two transfers,
    two ease measures (layers as in the module notes)."""
    steps = [
        ("generate_body_by_scan_fit", dict(scan=1, label=FITTED_LABEL)),
        (
            "compute_deformation_model",
            dict(
                model_file=MODEL,
                dataset=dataset_rel,
                any_body=True,
                exclude_styles=",".join(styles),
                tune_field_anchor=False,
                overwrite=True,
            ),
        ),
    ]
    for i in range(len(styles)):
        steps.append(
            ("apply_garment_style_transfer", dict(model_file=MODEL, standard_body=0, target_body=4, garment=2 + i))
        )
    for i in range(len(styles)):
        steps.append(("compute_scalar_by_ease", dict(mesh=5 + i, body=4, reference=2 + i, reference_body=0)))
    return FilterScript(path="transfer.mlx", filters=[filter_to_mlx(get_filter(n), v) for n, v in steps])


def _r3(v):
    """A length (mm, cm) or fraction rounded to 3 decimals; None kept."""
    return None if v is None else round(float(v), 3)


def _garment_numbers(transfer: dict, ease: dict) -> dict:
    st = transfer["stats"]
    prop, ref = ease["proportions"], ease["reference_proportions"]
    return {
        "r_ab": round(float(transfer["r_ab"]), 6),
        **{f"inside_{d}mm": int(st[f"inside_{d}mm"]) for d in (0, 1, 2, 5)},
        "ease_mm": {k: _r3(v) for k, v in ease["ease_mm"].items()},
        "design_ease_mm": {k: _r3(v) for k, v in ease["reference_ease_mm"].items()},
        "mean_ease_mm": _r3(ease["mean_ease_mm"]),
        "mean_abs_ease_difference_mm": _r3(ease["mean_abs_ease_difference_mm"]),
        "proportions": {k: _r3(prop.get(k)) for k in PROPORTION_KEYS},
        "design_proportions": {k: _r3(ref.get(k)) for k in PROPORTION_KEYS},
    }


def expected_numbers(doc: dict, styles=STYLES) -> dict:
    """The key numbers of a replay's results document (``results.json``)."""
    f = [x["result"] for x in doc["filters"]]
    fit, model, n = f[0], f[1], len(styles)
    return {
        "fit": {
            **{k: fit[k] for k in ("units", "up", "components_dropped", "holes", "inside_family_span")},
            **{
                k: _r3(fit[k])
                for k in (
                    "scan_to_body_mean_mm",
                    "scan_to_body_p95_mm",
                    "scan_to_body_max_mm",
                    "body_to_scan_mean_mm",
                    "body_to_scan_p95_mm",
                )
            },
            "self_intersecting_faces": int(fit["self_intersecting_faces"]),
            "measurements_cm": {k: _r3(fit[k]) for k in ("height", "bust", "waist", "hip")},
        },
        "model_family": list(model["family"]),
        "model_styles": len(model["styles"]),
        "model_excluded": list(model["excluded"]),
        "garments": {s: _garment_numbers(f[2 + i], f[2 + n + i]) for i, s in enumerate(styles)},
        "layers": [x["label"] for x in doc["layers"]],
    }


def _check_dataset(ds) -> None:
    mpath = os.path.join(ds.root, "manifest.json")
    missing = [s for s in STYLES if ds.standard_body not in ds.garments.get(s, {})]
    if missing:
        raise BadDatasetError(
            f"{mpath}: the project needs the styles {', '.join(STYLES)} draped on the standard body "
            f"'{ds.standard_body}'; missing: {', '.join(missing)}"
        )


def _write_inputs(ds, scan, tmp: str, dataset_rel: str) -> None:
    """The project's layers, project.mlp and transfer.mlx into ``tmp``."""
    std = ds.standard_body
    V, F, _ = scan
    write_mesh(os.path.join(tmp, "0_standard_body.ply"), *ds.bodies[std])
    write_mesh(os.path.join(tmp, "1_scan.ply"), V, F)
    layers = [ProjectLayer(f"standard_body_{std}", "0_standard_body.ply"), ProjectLayer(SCAN_LABEL, "1_scan.ply")]
    for i, s in enumerate(STYLES):
        fn = f"{2 + i}_{s}_{std}.ply"
        write_mesh(os.path.join(tmp, fn), *ds.garments[s][std])
        layers.append(ProjectLayer(f"{s}_{std}", fn))
    write_text(os.path.join(tmp, "project.mlp"), project_text(layers, tmp))
    write_script(project_script(dataset_rel=dataset_rel), os.path.join(tmp, "transfer.mlx"))


def build_own_body_project(dataset, out, *, force: bool = False, log=None) -> dict:
    """Write ``out/own_body`` from ``dataset`` and replay it once to record
    its expected numbers.

    Parameters
    ----------
    dataset : str
        the dataset folder (its standard body and the drapes of
        :data:`STYLES` on it; its other bodies are the model's family); the
        script names it relative to the project.
    out : str
        the folder that holds the project (e.g. ``sample_projects``); it must exist.
    force : bool
        replace an existing project folder (only a project folder this
        tool wrote, or an empty one).

    Returns
    -------
    dict
        the expected numbers (also in ``expected.json``).

    Raises
    ------
    BadFileError
        ``out`` does not exist; the project folder may not be written
        (:func:`gst_filters.io.atomic.check_output_folder`); it exists and
        not ``force``.
    BadDatasetError
        a bad dataset, or one without the styles' drapes on its standard body.
    """
    log = log or (lambda m: None)
    out = os.path.abspath(os.fspath(out))
    if not os.path.isdir(out):
        raise BadFileError(f"{out}: folder does not exist")
    final = os.path.join(out, PROJECT)
    check_output_folder(final, kind="project", inputs=[dataset], force=force)
    ds = read_dataset(dataset)
    _check_dataset(ds)
    dataset_rel = os.path.relpath(os.path.abspath(ds.root), final).replace(os.sep, "/")
    scan = customer_scan()
    facts = scan[2]
    log(f"{PROJECT}: scan of {facts['made_measurements_cm']}: {facts['vertices']} vertices, {facts['faces']} faces")
    with staging_folder(final, replace=True, marker="project") as tmp:
        _write_inputs(ds, scan, tmp, dataset_rel)
        # replayed where it is built: beside the final folder, so its relative paths hold
        with tempfile.TemporaryDirectory(prefix=f".{PROJECT}.replay-", dir=out) as replay:
            doc = run_script_to_folder(
                os.path.join(tmp, "transfer.mlx"),
                os.path.join(replay, "out"),
                project_path=os.path.join(tmp, "project.mlp"),
            )
        exp = {
            "project": PROJECT,
            "standard_body": ds.standard_body,
            "dataset": dataset_rel,
            "customer_cm": dict(CUSTOMER),
            "scan": {k: scan[2][k] for k in ("vertices", "faces", "holes", "stray_components", "pieces")},
            **expected_numbers(doc),
        }
        write_text(os.path.join(tmp, "expected.json"), dump_json(exp))
        write_text(os.path.join(tmp, "README.md"), readme(exp))
    fit = exp["fit"]
    log(
        f"{PROJECT}: fit scan -> body {fit['scan_to_body_mean_mm']:.2f} mm mean; "
        + ", ".join(
            f"{s}: r_AB {g['r_ab']:.4f}, {g['inside_1mm']} vertices > 1 mm inside" for s, g in exp["garments"].items()
        )
    )
    return exp


def _cell(v, fmt: str = "{:.1f}") -> str:
    return "-" if v is None else fmt.format(v)


def _ease_table(exp: dict) -> str:
    g = {s: exp["garments"][s] for s in STYLES}
    head = "| region | " + " | ".join(f"{s} on the customer | {s} as designed" for s in g) + " |"
    rule = "|---|" + "---:|---:|" * len(g)
    rows = [head, rule]
    for r in REGIONS:
        cells = [c for s in g for c in (_cell(g[s]["ease_mm"][r]), _cell(g[s]["design_ease_mm"][r]))]
        if any(c != "-" for c in cells):
            rows.append(f"| {r} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _garment_rows(exp: dict) -> str:
    rows = []
    for s in STYLES:
        g = exp["garments"][s]
        inside = " / ".join(str(g[f"inside_{d}mm"]) for d in (0, 1, 2, 5))
        p, q = g["proportions"], g["design_proportions"]
        rows += [
            f"| {s}: r_AB(transferred, standard) | {g['r_ab']:.4f} |",
            f"| {s}: vertices inside the fitted body (0 / 1 / 2 / 5 mm) | {inside} |",
            f"| {s}: mean ease, mm (mean abs difference from the design) | {g['mean_ease_mm']:.1f} "
            f"({g['mean_abs_ease_difference_mm']:.1f}) |",
            f"| {s}: hem above the hip / above the knee, cm (as designed) | {_cell(p['hem_to_hip'])} / "
            f"{_cell(p['hem_to_knee'])} ({_cell(q['hem_to_hip'])} / {_cell(q['hem_to_knee'])}) |",
            f"| {s}: hem fraction hip -> knee (as designed) | {_cell(p['hem_fraction'], '{:.2f}')} "
            f"({_cell(q['hem_fraction'], '{:.2f}')}) |",
        ]
        if p["sleeve_to_elbow"] is not None or q["sleeve_to_elbow"] is not None:
            rows.append(
                f"| {s}: sleeve end to elbow, cm (as designed) | {_cell(p['sleeve_to_elbow'])} "
                f"({_cell(q['sleeve_to_elbow'])}) |"
            )
    return "\n".join(rows)


def readme(exp: dict) -> str:
    """The project's README.md from its expected numbers."""
    std, ds, fit, c = exp["standard_body"], exp["dataset"], exp["fit"], exp["customer_cm"]
    s0, s1 = STYLES
    m, sc = fit["measurements_cm"], exp["scan"]
    islands = sc["pieces"] - 1 - sc["stray_components"]
    pieces = "the body, a speck beside the knee, a box inside the chest" + (
        f" and {islands} small piece{'s' if islands > 1 else ''} the holes cut off the body" if islands > 0 else ""
    )
    fam = ", ".join(exp["model_family"])
    err = " / ".join(f"{fit[f'scan_to_body_{k}_mm']:.2f}" for k in ("mean", "p95", "max"))
    intro = (
        f"A customer who is none of the dataset's bodies (height {c['height']}, bust {c['bust']}, waist "
        f"{c['waist']}, hip {c['hip']} cm) brings a scan, `1_scan.ply`, as a scanner writes it: another "
        f"topology than the bodies' ({sc['vertices']:,} vertices, {sc['faces']:,} triangles), {sc['holes']} "
        f"holes where the scanner did not see, {sc['pieces']} pieces ({pieces}), in millimetres and y up "
        "(made from the Anny model by `scripts/make_own_body_project.py`)."
    )
    what = (
        f"The project fits the bodies' topology to the scan, learns the model for any body from the "
        f"dataset's family ({fam}) with the two garments left out (`AnyBody`, `ExcludeStyles`: the "
        f"garments are new to the model), transfers a T-shirt (`{s0}`) and a dress (`{s1}`) designed on "
        f"the standard body `{std}` to the fitted body (each then brought back to its own lengths there, as "
        f"fabric keeps them: the Apply filter's `RestLengths`), and measures how each fits the customer (ease "
        f"per body region, where the hem and the sleeves end) against the design on `{std}`."
    )
    return f"""# Sample project `{PROJECT}`: garments on a customer's own body

{textwrap.fill(intro, 84)}

{textwrap.fill(what, 84)}

Run it (from this folder's parent, the dataset beside it in `{ds.removeprefix("../")}/`):

    gst run {PROJECT}/transfer.mlx --project {PROJECT}/project.mlp -o out/{PROJECT}

Then open `out/{PROJECT}/project.mlp` in MeshLab: layer 0 the standard body, 1 the
scan, 2 the T-shirt and 3 the dress on the standard body, 4 the fitted body (the
bodies' topology, metres, z up; vertex quality = distance to the scan, m), 5 the
T-shirt and 6 the dress on the fitted body (vertex quality = the ease difference from
the design, m: blue looser, red tighter; attributes `ease`, `ease_region`,
`fold_curvature`, `body_signed_distance`). `out/{PROJECT}/results.json` holds every
filter's numbers and `out/{PROJECT}/{MODEL}` the model the script learned.

The same steps from the command line (`gst transfer` takes the raw scan: it fits
it on the way and pushes the garment out of the fitted body, then out of the scan
itself, its holes closed):

    mkdir -p out
    gst body fit {PROJECT}/1_scan.ply -o out/customer.ply
    gst learn {ds.removeprefix("../")} --any-body --exclude-styles {s0},{s1} -o out/any_body.npz
    gst transfer out/any_body.npz {PROJECT}/2_{s0}_{std}.ply --standard-body {PROJECT}/0_standard_body.ply \\
        --target-body {PROJECT}/1_scan.ply -o out/{s0}_customer.ply

The command line's garment differs from the replay's by the second collision
step, against the scan itself (the Apply filter pushes the garment out of the
fitted body only).

## Expected key numbers (`expected.json`)

| quantity | value |
|---|---:|
| scan units, up axis, pieces dropped | {fit["units"]}, {fit["up"]}, {fit["components_dropped"]} |
| fit error scan -> body, mean / p95 / max (mm) | {err} |
| fit error body -> scan, mean / p95 (mm) | {fit["body_to_scan_mean_mm"]:.2f} / {fit["body_to_scan_p95_mm"]:.2f} |
| fitted body: height, bust, waist, hip (cm) | {m["height"]:.1f}, {m["bust"]:.1f}, {m["waist"]:.1f}, {m["hip"]:.1f} |
| model: family bodies, styles learned from | {len(exp["model_family"])}, {exp["model_styles"]} |
{_garment_rows(exp)}

Ease per body region (mm: the garment's clearance to the body, its signed
distance, area-weighted over the garment's vertices nearest to the region;
"-" where the region holds under 2 % of the garment), on the customer's fitted
body and as designed on `{std}`:

{_ease_table(exp)}
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description="Write the sample project own_body (a customer's scan, garments of DATASET transferred "
        "to it) into FOLDER and record its expected numbers by replaying its script once."
    )
    ap.add_argument("dataset")
    ap.add_argument("-o", "--output", required=True, help="folder that holds the project (must exist)")
    ap.add_argument("--force", action="store_true", help="replace an existing own_body project folder")
    a = ap.parse_args(argv)
    try:
        build_own_body_project(a.dataset, a.output, force=a.force, log=print)
    except GSTError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
