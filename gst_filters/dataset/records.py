"""The manifest and the times of a build, assembled from its jobs' summaries.

The manifest depends only on the inputs: it is assembled in the job list's
order, whatever the order the jobs finished in, and holds no wall-clock
time; the times go to ``times.json`` beside it (:data:`TIMES_FILE`).
"""

from __future__ import annotations

from gst_filters.dataset.read import FORMAT, TIMES_FILE, VERSION

__all__ = ["new_manifest", "new_times", "style_records", "build_record"]


def new_manifest(standard_body: str) -> dict:
    """A manifest without bodies and styles yet."""
    return {"format": FORMAT, "version": VERSION, "standard_body": standard_body, "bodies": {}, "styles": {}}


def new_times() -> dict:
    """The times of a build without styles yet."""
    return {
        "format": "gst-dataset-times",
        "version": 1,
        "note": "wall-clock seconds; differ from run to run (manifest.json does not)",
        "styles": {},
    }


def _drape_entry(r: dict) -> dict:
    """A job's statistics as the manifest records them (``steps`` and
    ``max_stretch`` added)."""
    s = dict(r["stats"])
    s["steps"] = int(s.get("sew_steps", 0)) + int(s.get("settle_steps", 0))
    s["max_stretch"] = s.get("gates", {}).get("stretch_max")
    return s


def style_records(
    style, mine: list, *, standard_body: str, perturbed: bool, partial: bool = False
) -> tuple[dict, dict, bool]:
    """The manifest entry and the times of one style.

    Parameters
    ----------
    style : StyleSource
    mine : list of (DrapeJob, dict or None)
        the style's jobs in list order, each with its summary (None: not
        run, as after a failure that stopped the build).
    standard_body : str
    perturbed : bool
        whether the build makes perturbed drapes.
    partial : bool
        a failed drape on a body other than the standard body leaves that
        body out of the style (its reasons under ``failed_bodies``) instead
        of the style out of the dataset.

    Returns
    -------
    entry : dict
        the style's manifest entry (under ``styles``, or under ``failed``
        with its ``reasons``).
    times : dict
        its entry of ``times.json``.
    kept : bool
        False where the style failed: a drape failed (but for the perturbed
        one) or its drapes do not share one topology.
    """
    entry = {"type": style.garment_type, "params": style.params, **style.info}
    if perturbed and not style.perturbed:
        entry["no_perturbed"] = True
    times: dict = {"drape": {}}
    reasons: list[str] = []
    pert_reasons: list[str] = []
    drape_stats: dict = {}
    garments: dict = {}
    pert: dict = {}
    failed_bodies: dict = {}
    shas: set[str] = set()
    for j, r in mine:
        if r is None:
            continue
        if r["status"] != "ok" and j.kind == "perturbed":
            # only the noise-floor drape failed: the style stays, without
            # its perturbed drape (the evaluation then has no noise-floor
            # row for it); the reasons are kept
            pert_reasons += [f"{j.body} (perturbed): {m}" for m in r["failures"]]
        elif r["status"] != "ok" and partial and j.body != standard_body:
            failed_bodies[j.body] = list(r["failures"])
        elif r["status"] != "ok":
            reasons += [f"{j.body}: {m}" for m in r["failures"]]
        if r["stats"] is not None:
            if r.get("faces_sha256"):  # None: a failure reused (no mesh kept)
                shas.add(r["faces_sha256"])
            if j.kind == "perturbed":
                entry.setdefault("perturbed_drape", {})[j.body] = _drape_entry(r)
            else:
                drape_stats[j.body] = _drape_entry(r)
        if j.kind == "perturbed":
            times.setdefault("perturbed", {})[j.body] = r["seconds"]
        else:
            times["drape"][j.body] = r["seconds"]
        if r["status"] == "ok":
            (pert if j.kind == "perturbed" else garments)[j.body] = j.rel
    if not reasons and len(shas) > 1:
        reasons.append("the drapes on different bodies do not share one topology")
    entry["drape"] = drape_stats
    if reasons:
        entry["reasons"] = reasons + pert_reasons
        return entry, times, False
    st0 = drape_stats[standard_body]
    entry.update(garments=garments, vertices=int(st0["vertices"]), faces=int(st0["faces"]))
    if pert:
        entry["perturbed"] = pert
    if pert_reasons:
        entry["perturbed_failed"] = pert_reasons
    if failed_bodies:
        entry["failed_bodies"] = dict(sorted(failed_bodies.items()))
    return entry, times, True


def build_record(
    generator: str,
    params,
    *,
    perturbed: bool,
    perturbation: float,
    seed: int,
    perturbed_bodies: list[str],
    standard_body: str,
    styles: list[str],
    bodies: list[str],
) -> dict:
    """The manifest's ``build`` entry: what the build was asked for."""
    return {
        "generator": generator,
        "drape_params": params.to_dict(),
        "perturbed": bool(perturbed),
        "perturbation_m": float(perturbation) if perturbed else None,
        "seed": int(seed) if perturbed else None,
        **({"perturbed_bodies": perturbed_bodies} if perturbed and perturbed_bodies != [standard_body] else {}),
        "styles": styles,
        "bodies": bodies,
        "times_file": TIMES_FILE,
    }
