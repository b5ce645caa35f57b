"""The demo job (``gst demo``): synthetic sample -> model -> transfer -> layers.

A self-contained job on generated data (the README's main job replays the
real sample project ``sample_projects/tshirt_apple`` instead):

1. a synthetic sample (:mod:`gst_filters.dataset.synthetic`): the banana standard
   body, a pear and an apple body, and ``n_styles`` garment styles draped on
   all three; the last style is held out;
2. ``dataset/``: the other styles as a dataset folder (``docs/dataset.md``),
   so ``gst learn`` can be run on it;
3. a model per target body learned from the dataset (``model_<body>.npz``);
4. the held-out garment transferred to each target body in every mode, with
   fit and style metrics against the held-out style's own garment on that
   body (the "re-draped" reference) in ``summary.json``;
5. ``layers/<body>/``: PLY layers in the project's order (0 standard body,
   1 target body, 2 standard garment, 3 re-draped garment, 4 transferred
   garment), with vertex quality and colours.

Everything is written to a temporary folder beside the output and moved into
place at the end, so a failure leaves no partial output.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time

import numpy as np

from gst_filters.errors import BadFileError

__all__ = ["run_demo", "DEMO_FILES"]

#: top-level entries a demo writes into its output folder
DEMO_FILES = ("dataset", "heldout", "layers", "model_pear.npz", "model_apple.npz", "summary.json")


def _metrics(Vg, Fg, V, Vref, sd_fn) -> dict:
    from gst_filters.geometry.curvature import fold_curvature_difference
    from gst_filters.geometry.fit_metrics import distance_summary, inside_counts, surface_distance

    _, r_ab = fold_curvature_difference(Vg, Fg, V, Fg)
    _, r_ref = fold_curvature_difference(Vref, Fg, V, Fg)
    sd = sd_fn(V)
    out = {"r_ab_vs_standard": r_ab, "r_ab_vs_redraped": r_ref, **inside_counts(sd),
           **distance_summary(np.linalg.norm(V - Vref, axis=1), "vertex_distance_"),
           **distance_summary(surface_distance(V, Vref, Fg), "surface_distance_")}
    return {k: (round(v, 6) if isinstance(v, float) else v) for k, v in out.items()}


def run_demo(out, *, seed: int = 0, force: bool = False, n_styles: int = 8,
             body_res=(64, 60), garment_res=(96, 60), log=print) -> dict:
    """Run the demo into folder ``out``; return the summary (also written
    to ``out/summary.json``).

    Raises
    ------
    BadFileError
        ``out`` holds demo outputs and ``force`` is False, or ``out`` is a file.
    """
    from gst_filters.geometry.colormap import quality_to_rgba
    from gst_filters.geometry.curvature import fold_curvature
    from gst_filters.transfer.model import fit_model, training_set_from_dataset
    from gst_filters.geometry.fit_metrics import SurfaceQuery
    from gst_filters.transfer.garment import GarmentTransfer, result_fields
    from gst_filters.io.mesh import write_mesh
    from gst_filters.dataset.synthetic import make_sample

    out = os.path.abspath(os.fspath(out))
    if os.path.exists(out) and not os.path.isdir(out):
        raise BadFileError(f"{out}: exists and is not a folder")
    clash = [f for f in DEMO_FILES if os.path.exists(os.path.join(out, f))]
    if clash and not force:
        raise BadFileError(f"{out}: already holds demo output ({', '.join(clash)}); use --force to replace it")
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise BadFileError(f"{out}: folder {parent} does not exist")
    t_start = time.perf_counter()
    tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.", dir=parent)
    try:
        smp = make_sample(seed, n_styles=n_styles, targets=("pear", "apple"),
                          body_res=body_res, garment_res=garment_res)
        styles = sorted(smp.styles)
        held = styles[-1]
        train = {s: smp.styles[s] for s in styles[:-1]}
        log(f"sample: {len(smp.bodies)} bodies of {smp.bodies['banana'][1].shape[0]} faces, "
            f"{len(styles)} styles of {smp.styles[held]['banana'][0].shape[0]} vertices "
            f"(held out: {held})")
        from gst_filters.dataset.synthetic import Sample

        Sample(standard_body="banana", bodies=smp.bodies, body_params=smp.body_params,
               styles=train, style_params={s: smp.style_params[s] for s in train}).write(
            os.path.join(tmp, "dataset"))
        os.makedirs(os.path.join(tmp, "heldout"))
        for b, (V, F) in smp.styles[held].items():
            write_mesh(os.path.join(tmp, "heldout", f"{held}_{b}.ply"), V, F)
        Vs, Fb = smp.bodies["banana"]
        Vg, Fg = smp.styles[held]["banana"]
        gt = GarmentTransfer(Vs, Fb, Vg, Fg)
        summary = {"seed": seed, "held_out_style": held, "training_styles": styles[:-1],
                   "standard_body": "banana", "targets": {}}
        for tb in ("pear", "apple"):
            ts = training_set_from_dataset(os.path.join(tmp, "dataset"), tb)
            model = fit_model(ts)
            model.save(os.path.join(tmp, f"model_{tb}.npz"))
            Vt, _ = smp.bodies[tb]
            Vref = smp.styles[held][tb][0]
            q = SurfaceQuery(Vt, Fb, what=f"body '{tb}'")
            modes = {}
            results = {}
            for mode in ("mean", "predicted", "body"):
                res = gt.to_body(Vt, model=model, mode=mode, body=q)
                results[mode] = res
                modes[mode] = _metrics(Vg, Fg, res.V, Vref, q.signed_distance)
            # baselines: the untouched garment, and the reference itself
            from gst_filters.transfer.garment import resolve_penetration

            Vu, _, _ = resolve_penetration(Vg, Fg, q, neighbours=gt.neighbours)
            modes["untouched_pushed_out"] = _metrics(Vg, Fg, Vu, Vref, q.signed_distance)
            modes["redraped_reference"] = _metrics(Vg, Fg, Vref, Vref, q.signed_distance)
            summary["targets"][tb] = {"model": f"model_{tb}.npz", **model.summary(),
                                      "modes": modes}
            # layers in project order
            d = os.path.join(tmp, "layers", tb)
            os.makedirs(d)
            res = results["mean"]
            fields = result_fields(Vg, Fg, res)
            r_std = fold_curvature(Vg, Fg)
            r_ref = fold_curvature(Vref, Fg)
            write_mesh(os.path.join(d, "0_standard_body_banana.ply"), Vs, Fb)
            write_mesh(os.path.join(d, f"1_target_body_{tb}.ply"), Vt, Fb)
            write_mesh(os.path.join(d, f"2_standard_garment_{held}.ply"), Vg, Fg, quality=r_std,
                       colors=quality_to_rgba(r_std, (-1, 1)), attributes={"fold_curvature": r_std})
            dist = np.linalg.norm(res.V - Vref, axis=1)
            write_mesh(os.path.join(d, f"3_redraped_garment_{held}.ply"), Vref, Fg, quality=r_ref,
                       colors=quality_to_rgba(r_ref, (-1, 1)),
                       attributes={"fold_curvature": r_ref, "distance_to_transferred": dist})
            write_mesh(os.path.join(d, f"4_transferred_garment_{held}.ply"), res.V, Fg,
                       quality=fields["fold_curvature"],
                       colors=quality_to_rgba(fields["fold_curvature"], (-1, 1)),
                       attributes={**fields, "distance_to_redraped": dist})
            log(f"{tb}: model of {model.n_components} components from {len(ts.styles)} styles; "
                f"mean mode: vertex distance to re-draped "
                f"{modes['mean']['vertex_distance_mean'] * 1000:.1f} mm (untouched "
                f"{modes['untouched_pushed_out']['vertex_distance_mean'] * 1000:.1f} mm), "
                f"r_AB {modes['mean']['r_ab_vs_standard']:.4f}, "
                f"{modes['mean']['inside_1mm']} vertices > 1 mm inside")
        with open(os.path.join(tmp, "summary.json"), "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2, sort_keys=True)
            fh.write("\n")
        # move into place
        os.makedirs(out, exist_ok=True)
        for name in sorted(os.listdir(tmp)):
            dst = os.path.join(out, name)
            if os.path.isdir(dst) and not os.path.islink(dst):
                shutil.rmtree(dst)
            elif os.path.lexists(dst):
                os.unlink(dst)
            os.replace(os.path.join(tmp, name), dst)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    # wall time is reported, not stored: the output files are deterministic
    summary["seconds"] = round(time.perf_counter() - t_start, 2)
    return summary
