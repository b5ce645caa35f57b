"""Every bad input is one line: ``error: <file>: <problem>``, exit code 2, nothing written.

The top-level handler (runner/cli.py) turns whatever a command raises into
one line and an exit code (each path by a library call made to raise), and
the real cases: meshes, projects, scripts, model files, settings, paths.
"""

import errno
import os
import struct

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import grid_mesh

import runner.commands.filters
import runner.commands.script
from gst_filters.errors import BadFileError
from gst_filters.io.mesh import write_mesh
from runner.cli import main

SCRIPT = "<!DOCTYPE FilterScript>\n<FilterScript>\n {}\n</FilterScript>\n"


def invoke(*args, env=None):
    return CliRunner().invoke(main, [str(a) for a in args], env=env)


def _raiser(exc):
    def boom(*a, **k):
        raise exc

    return boom


# -- the handler: each kind of exception ---------------------------------------
@pytest.mark.parametrize(
    "exc, code, line",
    [
        (
            BadFileError("f.ply: cannot read mesh (Unable to open file\nError details:\n Header not found)"),
            2,
            "error: f.ply: cannot read mesh (Unable to open file; Error details:; Header not found)",
        ),
        (
            PermissionError(errno.EACCES, "Permission denied", "/data/out.ply"),
            2,
            "error: /data/out.ply: Permission denied",
        ),
        (
            FileNotFoundError(errno.ENOENT, "No such file or directory", "/data/gone"),
            2,
            "error: /data/gone: No such file or directory",
        ),
        (IsADirectoryError(errno.EISDIR, "Is a directory", "/data"), 2, "error: /data: Is a directory"),
        (
            NotADirectoryError(errno.ENOTDIR, "Not a directory", "/data/f.ply/x"),
            2,
            "error: /data/f.ply/x: Not a directory",
        ),
        (OSError(errno.ENOSPC, "No space left on device"), 2, "error: No space left on device"),
        (
            OSError(errno.ENOSPC, "No space left on device", "/data/out.ply"),
            2,
            "error: /data/out.ply: No space left on device",
        ),
        (
            OSError(errno.EROFS, "Read-only file system", "/mnt/cd/out.ply"),
            2,
            "error: /mnt/cd/out.ply: Read-only file system",
        ),
        (
            MemoryError("Unable to allocate 28.7 GiB for an array with shape (1000000000, 3) and data type float64"),
            2,
            "error: not enough memory for gst filters (Unable to allocate 28.7 GiB for an array with shape "
            "(1000000000, 3) and data type float64)",
        ),
        (MemoryError(), 2, "error: not enough memory for gst filters"),
        (KeyboardInterrupt(), 130, "error: interrupted"),
        (RuntimeError("boom\nand more"), 1, "error: internal error: RuntimeError: boom; and more (please report this)"),
        (
            OSError(errno.EIO, "Input/output error", "/dev/sda"),
            1,
            "error: internal error: OSError: [Errno 5] Input/output error: '/dev/sda' (please report this)",
        ),
        (ValueError(), 1, "error: internal error: ValueError (please report this)"),
    ],
    ids=lambda x: type(x).__name__ if isinstance(x, BaseException) else None,
)
def test_every_exception_is_one_line(monkeypatch, exc, code, line):
    monkeypatch.setattr(runner.commands.filters, "all_filters", _raiser(exc))
    r = invoke("filters")
    assert (r.exit_code, r.output) == (code, line + "\n")


def test_gst_debug_shows_the_traceback(monkeypatch):
    monkeypatch.setattr(runner.commands.filters, "all_filters", _raiser(RuntimeError("boom")))
    r = invoke("filters", env={"GST_DEBUG": "1"})
    assert r.exit_code == 1
    assert r.output.startswith("Traceback (most recent call last):\n") and "RuntimeError: boom\n" in r.output
    assert r.output.endswith("\nerror: internal error: RuntimeError: boom (please report this)\n")
    r = invoke("filters", env={"GST_DEBUG": "0"})
    assert r.output == "error: internal error: RuntimeError: boom (please report this)\n"


def test_a_subcommand_of_a_group_is_handled_too(monkeypatch, tmp_path):
    out = tmp_path / "s.mlx"
    exc = PermissionError(errno.EACCES, "Permission denied", str(out))
    monkeypatch.setattr(runner.commands.script, "write_script", _raiser(exc))
    r = invoke("script", "export", "Remove Duplicate Vertices", "-o", out)
    assert (r.exit_code, r.output) == (2, f"error: {out}: Permission denied\n")
    assert os.listdir(tmp_path) == []


# -- the OS's refusals, for real ------------------------------------------------
@pytest.mark.parametrize("target", ["/proc/x", "/proc/x/y.mlx", "/sys/x.mlx"])
def test_a_read_only_place_is_one_line(target):
    r = invoke("script", "export", "Remove Duplicate Vertices", "-o", target)
    assert r.exit_code == 2 and r.output.startswith(f"error: {target}: ") and r.output.count("\n") == 1, r.output
    assert not os.path.exists(target)


def test_gst_run_into_proc_is_one_line(tmp_path):
    V, F = grid_mesh(3, 3)
    write_mesh(tmp_path / "g.ply", V, F)
    (tmp_path / "s.mlx").write_text(SCRIPT.format('<filter name="Remove Duplicate Vertices"/>'))
    r = invoke("run", tmp_path / "s.mlx", "-i", tmp_path / "g.ply", "-o", "/proc/x", "--quiet")
    assert r.exit_code == 2 and r.output.startswith("error: /proc/x: ") and r.output.count("\n") == 1, r.output


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a folder without write permission")
def test_a_folder_without_write_permission_is_one_line(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        r = invoke("script", "export", "Remove Duplicate Vertices", "-o", locked / "s.mlx")
        assert r.exit_code == 2 and r.output.startswith(f"error: {locked / 's.mlx'}: ") and r.output.count("\n") == 1
        assert os.listdir(locked) == []
    finally:
        locked.chmod(0o755)


# -- bad input, for real: the exact line, exit 2, nothing written -------------
@pytest.fixture
def run_inputs(tmp_path):
    (tmp_path / "s.mlx").write_text(SCRIPT.format('<filter name="Remove Duplicate Vertices"/>'))
    V, F = grid_mesh(3, 3)
    write_mesh(tmp_path / "g.ply", V, F)
    return tmp_path


def _ply_text(verts, faces):
    head = (
        f"ply\nformat ascii 1.0\nelement vertex {len(verts)}\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    return head + "".join(f"{x} {y} {z}\n" for x, y, z in verts) + "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)


def _bad_meshes(d):
    """(file, its one-line problem) for each kind of bad mesh."""
    quad = [(0, 0, 0), ("nan", 1, 0), (1, 1, 0), (0, 1, 0)]
    (d / "nan.ply").write_text(_ply_text(quad, [(0, 1, 2), (0, 2, 3)]))
    head = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    (d / "huge.ply").write_bytes(head.encode() + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + b"\x03" + bytes(12))
    (d / "nan.obj").write_text("v 0 0 0\nv nan 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    (d / "short.obj").write_text("v 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n")
    (d / "junk.ply").write_text("junk\n")
    return [
        ("nan.ply", "vertex 1 has a non-finite coordinate"),
        ("huge.ply", "its PLY header claims 2000000000 vertices and 1 face, more than its 49 bytes of data can hold"),
        ("nan.obj", "4 vertices in the file, 3 loaded: a non-finite coordinate or a malformed line"),
        ("short.obj", "cannot read mesh (Vertex statement with fewer than 3 coords)"),
        ("junk.ply", "cannot read mesh (not a PLY file: it does not begin with 'ply')"),
        ("none.ply", "no such file"),
    ]


def test_bad_meshes_given_to_gst_run(run_inputs):
    d = run_inputs
    for name, problem in _bad_meshes(d):
        r = invoke("run", d / "s.mlx", "-i", d / name, "-o", d / "out", "--quiet")
        assert (r.exit_code, r.output) == (2, f"error: {d / name}: {problem}\n"), name
        assert not (d / "out").exists()


def test_bad_meshes_given_to_gst_transfer(run_inputs):
    d = run_inputs
    for name, problem in _bad_meshes(d):
        r = invoke(
            "transfer",
            "m.npz",
            d / name,
            "--standard-body",
            d / "g.ply",
            "--target-body",
            d / "g.ply",
            "-o",
            d / "out.ply",
            "--mode",
            "body",
        )
        assert (r.exit_code, r.output) == (2, f"error: {d / name}: {problem}\n"), name
        assert not (d / "out.ply").exists()


@pytest.mark.parametrize(
    "matrix, problem",
    [
        ("0 " * 16, "MLMatrix44 is all zeros"),
        ("1 0 0 0 0 1 0 0 0 0 0 0 0 0 0 1", "MLMatrix44 is singular (it flattens the mesh)"),
        (
            "1e300 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1",
            "MLMatrix44 has an entry of 1e+300, beyond 1000000 (not a mesh's placement)",
        ),
        ("1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 inf", "MLMatrix44 is not finite"),
    ],
)
def test_bad_project_matrices(run_inputs, matrix, problem):
    d = run_inputs
    (d / "p.mlp").write_text(
        "<!DOCTYPE MeshLabDocument>\n<MeshLabProject>\n <MeshGroup>\n"
        f'  <MLMesh label="g" filename="g.ply" visible="1">\n   <MLMatrix44>\n{matrix}\n</MLMatrix44>\n  </MLMesh>\n'
        " </MeshGroup>\n</MeshLabProject>\n"
    )
    r = invoke("run", d / "s.mlx", "--project", d / "p.mlp", "-o", d / "out", "--quiet")
    assert (r.exit_code, r.output) == (2, f"error: {d / 'p.mlp'}:5: layer 0 ('g'): {problem}\n")
    assert not (d / "out").exists()


@pytest.mark.parametrize(
    "body, problem",
    [
        (
            '<filter name="Hausdorff Distance">\n'
            '  <Param name="SampledMesh" type="RichMesh" value="99999999999999999999"/>\n </filter>',
            "4: filter 'Hausdorff Distance': parameter 'SampledMesh': attribute value='99999999999999999999' "
            "is outside MeshLab's integer range -2147483648..2147483647",
        ),
        (
            '<filter name="Hausdorff Distance">\n'
            '  <Param name="MaxDist" type="RichAbsPerc" value="150" min="0" max="100"/>\n </filter>',
            "4: filter 'Hausdorff Distance': parameter 'MaxDist': value=150.0 is 150% of [min, max] = [0.0, 100.0]; "
            "a built-in filter's length is 0..100% of that range",
        ),
    ],
)
def test_bad_script_values(run_inputs, body, problem):
    d = run_inputs
    (d / "bad.mlx").write_text(SCRIPT.format(body))
    r = invoke("run", d / "bad.mlx", "-i", d / "g.ply", "-o", d / "out", "--quiet")
    assert (r.exit_code, r.output) == (2, f"error: {d / 'bad.mlx'}:{problem}\n")
    assert not (d / "out").exists()


def test_bad_model_files_given_to_gst_transfer(run_inputs):
    d = run_inputs
    np.save(d / "m.npy", np.zeros((3, 9)))
    os.replace(d / "m.npy", d / "m.npz")
    np.savez(d / "other.npz", a=np.zeros(3))
    for name, problem in [
        ("m.npz", "not a readable model file (File is not a zip file)"),
        ("other.npz", "not a gst-deformation-model or gst-any-body-model file"),
        ("none.npz", "no such model file"),
    ]:
        r = invoke(
            "transfer",
            d / name,
            d / "g.ply",
            "--standard-body",
            d / "g.ply",
            "--target-body",
            d / "g.ply",
            "-o",
            d / "out.ply",
        )
        assert (r.exit_code, r.output) == (2, f"error: {d / name}: {problem}\n"), name
        assert not (d / "out.ply").exists()


def test_a_garment_in_millimetres_or_away_from_the_body(tmp_path):
    V, F = grid_mesh(4, 4)  # the unit square: a bounding-box diagonal of 1.41 m
    write_mesh(tmp_path / "body.ply", V, F)
    write_mesh(tmp_path / "mm.ply", V * 1000, F)
    write_mesh(tmp_path / "away.ply", V + [0, 0, 9.8], F)
    common = ["--standard-body", tmp_path / "body.ply", "--target-body", tmp_path / "body.ply", "--mode", "body"]
    r = invoke("transfer", "m.npz", tmp_path / "mm.ply", "-o", tmp_path / "out.ply", *common)
    assert (r.exit_code, r.output) == (
        2,
        f"error: {tmp_path / 'mm.ply'}: its bounding box (1414 m) is 1000 times the standard body's (1.41 m): "
        "is it in millimetres? this tool works in metres\n",
    )
    r = invoke("transfer", "m.npz", tmp_path / "away.ply", "-o", tmp_path / "out.ply", *common)
    assert (r.exit_code, r.output) == (
        2,
        f"error: {tmp_path / 'away.ply'}: 9.8 m from the standard body: it must be placed on it\n",
    )
    assert not (tmp_path / "out.ply").exists()


@pytest.mark.parametrize(
    "args, line",
    [
        (
            ["learn", "ds", "--target", "t", "-o", "m.npz", "--max-distance", "-1"],
            "error: learn setting 'max_distance' must be > 0, got -1.0",
        ),
        (
            ["learn", "ds", "--target", "t", "-o", "m.npz", "--max-distance", "0"],
            "error: learn setting 'max_distance' must be > 0, got 0.0",
        ),
        (
            [
                "transfer",
                "m.npz",
                "g.ply",
                "--standard-body",
                "b.ply",
                "--target-body",
                "b.ply",
                "-o",
                "o.ply",
                "--clearance",
                "1e308",
            ],
            "error: transfer setting 'clearance' must be >= 0 and <= 0.05, got 1e+308",
        ),
        (
            [
                "transfer",
                "m.npz",
                "g.ply",
                "--standard-body",
                "b.ply",
                "--target-body",
                "b.ply",
                "-o",
                "o.ply",
                "--clearance",
                "nan",
            ],
            "error: transfer setting 'clearance' expects a finite number, got nan",
        ),
    ],
)
def test_settings_out_of_their_physical_range(tmp_path, monkeypatch, args, line):
    monkeypatch.chdir(tmp_path)
    r = invoke(*args)
    assert (r.exit_code, r.output) == (2, line + "\n")
    assert os.listdir(tmp_path) == []
