"""Make the sample projects: a MeshLab project and a filter script per
(garment, target body), generated from a dataset folder, with their expected
numbers.

    .venv/bin/python scripts/make_sample_projects.py DATASET -o FOLDER [--force]
        [--project NAME=STYLE:TARGET ...]

(``scripts/regenerate_samples`` runs it on ``sample_projects/``.)

Each project folder ``<out>/<name>/`` holds

* ``project.mlp`` with the layers of the project convention: 0 standard
  body, 1 target body, 2 standard garment, 3 re-draped garment (the style's
  own drape on the target body, for comparison), as binary PLY beside it;
* ``transfer.mlx``: learn the deformation model from the dataset with the
  project's garment left out (``ExcludeStyles``: the garment is new to the
  model, as in the evaluation), transfer the garment (layer 4, quality =
  fold curvature), the fold-curvature difference of the transferred and of
  the re-draped garment against the standard (Eq. 16; layers 5, 6), the
  signed distance of the re-draped garment to the target body (the
  transferred garment's is stored by the transfer itself) and the distance
  of the transferred to the re-draped garment;
* ``expected.json`` and ``README.md``: the key numbers of replaying the
  script (``gst run``), which the tests replay and compare.

The script names the dataset by a path relative to the script's folder
(``../dataset`` when the projects sit beside the dataset, as in
``sample_projects/``); the model it learns (``model_<target>.npz``, a
relative RichSaveFile) is written into the run's output folder, beside the
replayed layers (see docs/runner.md).  The projects use the filters'
defaults (mode ``field``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
from dataclasses import dataclass

from gst_filters.dataset.read import read_dataset
from gst_filters.errors import BadDatasetError, BadFileError, BadParameterError, GSTError
from gst_filters.evaluation.paper import paper_garment
from gst_filters.io.atomic import check_output_folder, dump_json, staging_folder, write_text
from gst_filters.io.mesh import write_mesh
from gst_filters.registry import get_filter
from gst_filters.transfer.params import LearnParams, TransferParams
from runner.engine import run_script_to_folder
from runner.mlp import ProjectLayer, project_text
from runner.mlx import FilterScript, filter_to_mlx, write_script

__all__ = [
    "ProjectSpec",
    "DEFAULT_PROJECTS",
    "parse_project_spec",
    "build_sample_projects",
    "expected_numbers",
    "project_script",
]


@dataclass(frozen=True)
class ProjectSpec:
    """A sample project: folder ``name``, the garment ``style`` (a dataset
    style name, or a paper garment key ``tshirt``/``dress``/``gown`` that is
    resolved to the first style of that type), the ``target`` body."""

    name: str
    style: str
    target: str


#: the paper-sized garments of the three types, on the two target bodies
DEFAULT_PROJECTS = (
    ProjectSpec("tshirt_apple", "tshirt", "apple"),
    ProjectSpec("dress_pear", "dress", "pear"),
    ProjectSpec("gown_apple", "gown", "apple"),
)


def parse_project_spec(text: str) -> ProjectSpec:
    """``NAME=STYLE:TARGET`` -> :class:`ProjectSpec`."""
    m = re.fullmatch(r"\s*([A-Za-z0-9_.-]+)\s*=\s*([^:\s]+)\s*:\s*([^:\s]+)\s*", str(text))
    if not m:
        raise BadParameterError(f"project must be NAME=STYLE:TARGET (e.g. tshirt_apple=tshirt_03:apple), got '{text}'")
    return ProjectSpec(*m.groups())


def _resolve_style(ds, spec: ProjectSpec) -> str:
    mpath = os.path.join(ds.root, "manifest.json")
    if spec.target not in ds.bodies or spec.target == ds.standard_body:
        raise BadDatasetError(
            f"{mpath}: project '{spec.name}': target body '{spec.target}' is not a "
            "non-standard body of the dataset ("
            + ", ".join(b for b in sorted(ds.bodies) if b != ds.standard_body)
            + ")"
        )
    if spec.style in ds.garments:
        style = spec.style
    else:
        cands = [
            s
            for s in ds.styles
            if (paper_garment(ds.manifest["styles"][s].get("type")) or {}).get("key") == spec.style
            and spec.target in ds.garments[s]
        ]
        if not cands:
            raise BadDatasetError(
                f"{mpath}: project '{spec.name}': no style named '{spec.style}' and no style of "
                f"that garment type draped on '{spec.target}'; give NAME=STYLE:TARGET with one of: "
                + ", ".join(ds.styles)
            )
        style = cands[0]
    if spec.target not in ds.garments[style]:
        raise BadDatasetError(f"{mpath}: project '{spec.name}': style '{style}' has no drape on '{spec.target}'")
    if len(ds.pairs(spec.target)) < 2:
        raise BadDatasetError(
            f"{mpath}: project '{spec.name}': learning without '{style}' needs another style draped on '{spec.target}'"
        )
    return style


def project_script(*, dataset_rel: str, target: str, style: str) -> FilterScript:
    """The sample project's filter script, at the filters' defaults."""
    model = f"model_{target}.npz"
    steps = [
        (
            "compute_deformation_model",
            dict(
                model_file=model,
                dataset=dataset_rel,
                target_body_name=target,
                exclude_styles=style,
                overwrite=True,
                tune_for_garment=2,
            ),
        ),
        ("apply_garment_style_transfer", dict(model_file=model)),
        ("compute_scalar_by_fold_curvature_difference", dict(mesh_a=4, mesh_b=2)),
        ("compute_scalar_by_fold_curvature_difference", dict(mesh_a=3, mesh_b=2)),
        # the transferred garment's own signed distance is stored by the
        # transfer (attribute body_signed_distance, inside counts in its
        # result); this one is the re-draped garment's, for comparison
        ("compute_scalar_by_body_signed_distance", dict(mesh=3, body=1)),
        # the distance to the re-draped garment goes into layer 4's attributes
        # (vertex_distance, surface_distance) only: its vertex quality and
        # colours stay the fold curvature that the transfer gave it
        ("compute_scalar_by_garment_distance", dict(mesh=4, reference=3, set_quality=False)),
    ]
    return FilterScript(path="transfer.mlx", filters=[filter_to_mlx(get_filter(n), v) for n, v in steps])


def expected_numbers(doc: dict) -> dict:
    """The key numbers of a replay's results document (``results.json``)."""
    f = [x["result"] for x in doc["filters"]]
    mm = lambda v: round(1000.0 * float(v), 3)  # noqa: E731
    return {
        "model_components": int(f[0]["components"]),
        "training_styles": list(f[0]["styles"]),
        "r_ab_transferred": round(float(f[2]["r_ab"]), 6),
        "r_ab_redraped": round(float(f[3]["r_ab"]), 6),
        "inside_0mm": int(f[1]["stats"]["inside_0mm"]),
        "inside_1mm": int(f[1]["stats"]["inside_1mm"]),
        "inside_2mm": int(f[1]["stats"]["inside_2mm"]),
        "inside_5mm": int(f[1]["stats"]["inside_5mm"]),
        "redraped_inside_1mm": int(f[4]["inside_1mm"]),
        "surface_mean_mm": mm(f[5]["surface_mean"]),
        "surface_p95_mm": mm(f[5]["surface_p95"]),
        "vertex_mean_mm": mm(f[5]["vertex_mean"]),
        "vertex_p95_mm": mm(f[5]["vertex_p95"]),
        "layers": [x["label"] for x in doc["layers"]],
    }


def _readme(spec, style, std, entry, exp, n_styles, mode) -> str:
    ratio = exp["r_ab_transferred"] / exp["r_ab_redraped"] if exp["r_ab_redraped"] > 0 else float("nan")
    inside = " / ".join(str(exp[f"inside_{d}mm"]) for d in (0, 1, 2, 5))
    return f"""# Sample project `{spec.name}`: {style} from {std} to {spec.target}

Garment style `{style}` (type `{entry.get("type", "")}`), designed and draped on the
standard body `{std}`, transferred to the `{spec.target}` body with a deformation
model learned from the other {n_styles - 1} styles of the dataset (the garment
itself is left out of the learning, `ExcludeStyles`), mode `{mode}`; the
learning also tunes mode field's loose anchor length on the garment's three
likest training styles (`TuneFieldAnchor`, `TuneForGarment` = layer 2;
docs/method.md).

Run it (from this folder's parent, the dataset beside it in `dataset/`):

    gst run {spec.name}/transfer.mlx --project {spec.name}/project.mlp -o out/{spec.name}

Then open `out/{spec.name}/project.mlp` in MeshLab: layer 0 standard body, 1 target
body, 2 standard garment, 3 re-draped garment (the style draped on the target
body), 4 transferred garment (vertex quality = fold curvature r, Eq. 15; its
attribute `vertex_distance` is the distance to layer 3), 5 and 6 the per-vertex
|delta r| (Eq. 16) of the transferred and the re-draped garment against the
standard. `out/{spec.name}/results.json` holds every filter's numbers, and
`out/{spec.name}/model_{spec.target}.npz` the model the script learned.

## Expected key numbers (`expected.json`)

| quantity | value |
|---|---:|
| r_AB(transferred, standard) | {exp["r_ab_transferred"]:.4f} |
| r_AB(re-draped, standard) | {exp["r_ab_redraped"]:.4f} |
| ratio | {ratio:.2f} |
| transferred vertices inside the target body (0 / 1 / 2 / 5 mm) | {inside} |
| re-draped vertices more than 1 mm inside the target body | {exp["redraped_inside_1mm"]} |
| point-to-surface distance to re-draped, mean / p95 (mm) | {exp["surface_mean_mm"]:.2f} / {exp["surface_p95_mm"]:.2f} |
| per-vertex distance to re-draped, mean / p95 (mm) | {exp["vertex_mean_mm"]:.2f} / {exp["vertex_p95_mm"]:.2f} |
| model components | {exp["model_components"]} |
"""


def build_sample_projects(dataset, out, specs=DEFAULT_PROJECTS, *, force: bool = False, log=None) -> dict:
    """Write the sample projects into folder ``out`` and replay each once
    to record its expected numbers.

    Parameters
    ----------
    dataset : str
        the dataset folder; the scripts name it relative to each project.
    out : str
        the folder of the projects (e.g. ``sample_projects``), which must exist.
    specs : sequence of ProjectSpec
    force : bool
        replace existing project folders of the same names (each only where
        it is a sample project, :func:`_is_project`, or empty).

    Returns
    -------
    dict name -> expected numbers (also in each ``expected.json``).

    Raises
    ------
    BadFileError
        ``out`` does not exist; a project folder may not be written
        (:func:`gst_filters.io.atomic.check_output_folder`: e.g. it holds the
        dataset or files this tool did not write); one exists and not ``force``.
    """
    log = log or (lambda m: None)
    out = os.path.abspath(os.fspath(out))
    if not os.path.isdir(out):
        raise BadFileError(f"{out}: folder does not exist")
    specs = list(specs)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise BadParameterError("sample projects have duplicate names: " + ", ".join(names))
    for s in specs:
        check_output_folder(os.path.join(out, s.name), kind="project", inputs=[dataset], force=force, ours=_is_project)
    ds = read_dataset(dataset)
    styles = {s.name: _resolve_style(ds, s) for s in specs}
    expected = {}
    for spec in specs:
        final = os.path.join(out, spec.name)
        with staging_folder(final, replace=True, marker="project") as tmp:
            _write_inputs(ds, spec, styles[spec.name], tmp, final)
        # replayed from where the project lives (its paths are relative)
        with tempfile.TemporaryDirectory(prefix=f".{spec.name}.replay-", dir=out) as replay:
            doc = run_script_to_folder(
                os.path.join(final, "transfer.mlx"),
                os.path.join(replay, "out"),
                project_path=os.path.join(final, "project.mlp"),
            )
        exp = _write_expected(ds, spec, styles[spec.name], final, doc)
        expected[spec.name] = exp
        log(
            f"{spec.name}: {styles[spec.name]} -> {spec.target}: r_AB {exp['r_ab_transferred']:.4f} "
            f"(re-draped {exp['r_ab_redraped']:.4f}), {exp['inside_1mm']} vertices > 1 mm "
            f"inside, {exp['surface_mean_mm']:.2f} mm to re-draped"
        )
    return expected


def _is_project(folder: str) -> bool:
    """A sample project written by this script (before it marked its
    folders): ``transfer.mlx``, ``project.mlp`` and an ``expected.json``
    naming the folder as its project."""
    try:
        with open(os.path.join(folder, "expected.json"), encoding="utf-8") as fh:
            named = json.load(fh).get("project")
    except (OSError, ValueError, AttributeError):
        return False
    files = all(os.path.isfile(os.path.join(folder, f)) for f in ("transfer.mlx", "project.mlp"))
    return files and named == os.path.basename(folder)


def _write_inputs(ds, spec: ProjectSpec, style: str, tmp: str, final: str) -> None:
    """The project's layers, project.mlp and transfer.mlx into ``tmp`` (to
    be published as ``final``)."""
    std = ds.standard_body
    files = [
        ("0_standard_body", ds.bodies[std]),
        ("1_target_body", ds.bodies[spec.target]),
        (f"2_{style}_{std}", ds.garments[style][std]),
        (f"3_{style}_{spec.target}_redraped", ds.garments[style][spec.target]),
    ]
    labels = [f"standard_body_{std}", f"target_body_{spec.target}", f"{style}_{std}", f"{style}_{spec.target}_redraped"]
    layers = []
    for (fn, (V, F)), label in zip(files, labels):
        write_mesh(os.path.join(tmp, fn + ".ply"), V, F)
        layers.append(ProjectLayer(label, os.path.join(final, fn + ".ply")))
    write_text(os.path.join(tmp, "project.mlp"), project_text(layers, final))
    ds_rel = os.path.relpath(os.path.abspath(ds.root), final).replace(os.sep, "/")
    write_script(project_script(dataset_rel=ds_rel, target=spec.target, style=style), os.path.join(tmp, "transfer.mlx"))


def _write_expected(ds, spec: ProjectSpec, style: str, final: str, doc: dict) -> dict:
    """``expected.json`` and ``README.md`` of a replayed project; its numbers."""
    mode, variant = TransferParams().mode, LearnParams().variant
    exp = {
        "project": spec.name,
        "style": style,
        "target": spec.target,
        "standard_body": ds.standard_body,
        "mode": mode,
        "variant": variant,
        **expected_numbers(doc),
    }
    write_text(os.path.join(final, "expected.json"), dump_json(exp), overwrite=True)
    write_text(
        os.path.join(final, "README.md"),
        _readme(spec, style, ds.standard_body, ds.manifest["styles"][style], exp, len(ds.pairs(spec.target)), mode),
        overwrite=True,
    )
    return exp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description="Write the sample projects of DATASET into OUTPUT and record "
        "their expected numbers by replaying each script once."
    )
    ap.add_argument("dataset")
    ap.add_argument("-o", "--output", required=True, help="folder of the projects (must exist)")
    ap.add_argument(
        "--project",
        action="append",
        default=[],
        help="NAME=STYLE:TARGET (repeatable; STYLE a dataset style or a garment type "
        "tshirt/dress/gown); default: tshirt_apple=tshirt:apple, dress_pear=dress:pear, "
        "gown_apple=gown:apple",
    )
    ap.add_argument("--force", action="store_true", help="replace existing project folders of the same names")
    a = ap.parse_args(argv)
    try:
        specs = [parse_project_spec(p) for p in a.project] if a.project else list(DEFAULT_PROJECTS)
        build_sample_projects(a.dataset, a.output, specs, force=a.force, log=print)
    except GSTError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
