"""Animated GIFs of frames of meshes (gst_filters.evaluation.animation.py)."""

import numpy as np
import pytest
from conftest import sphere

from gst_filters.errors import BadFileError, BadMeshError, BadParameterError
from gst_filters.evaluation.animation import FrameMesh, decimation, write_animation

pytest.importorskip("matplotlib")
Image = pytest.importorskip("PIL.Image")


def frames(n=4):
    """A ball moving right past a fixed, quality-coloured one."""
    V, F = sphere(0.1, 8)
    out = []
    for i in range(n):
        moving = FrameMesh(V + [0.3 * i, 0.0, 0.0], F, (0.2, 0.4, 0.9, 1.0), cull=True)
        out.append([(V, F, V[:, 2] + i), moving])
    return out


def pictures(path):
    im = Image.open(path)
    out = []
    for i in range(im.n_frames):
        im.seek(i)
        out.append(np.asarray(im.convert("RGB")))
    return out, im.info.get("duration")


def test_the_same_frames_give_the_same_bytes(tmp_path):
    a, b = tmp_path / "a.gif", tmp_path / "b.gif"
    info = write_animation(a, frames(), fps=10, size=(80, 60))
    write_animation(b, frames(), fps=10, size=(80, 60))
    assert a.read_bytes() == b.read_bytes()
    assert info["frames"] == 4 and info["frame_ms"] == 100
    pics, duration = pictures(a)
    assert len(pics) == 4 and pics[0].shape == (60, 80, 3) and duration == 100
    assert not np.array_equal(pics[0], pics[-1])
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_one_view_for_all_frames(tmp_path):
    # the fixed ball is drawn in the same place in every frame, although the
    # other one moves: the view's bounds are those of all frames
    V, F = sphere(0.1, 8)
    still = [[(V, F, (0.9, 0.1, 0.1, 1.0)), (V + [0.3 * i, 0.6, 0.0], F, (0.1, 0.1, 0.9, 1.0))] for i in range(3)]
    write_animation(tmp_path / "s.gif", still, fps=5, size=(120, 60), azimuth=0.0)
    pics, _ = pictures(tmp_path / "s.gif")
    red = [np.argwhere((p[:, :, 0] > 150) & (p[:, :, 2] < 80)) for p in pics]
    assert all(len(r) > 20 for r in red)
    assert all(np.array_equal(r.mean(axis=0).round(), red[0].mean(axis=0).round()) for r in red)


def test_culling_and_decimation_draw_fewer_faces(tmp_path):
    V, F = sphere(0.1, 16)
    full = write_animation(tmp_path / "a.gif", [[(V, F)]], fps=5, size=(40, 40))
    culled = write_animation(tmp_path / "b.gif", [[FrameMesh(V, F, cull=True)]], fps=5, size=(40, 40))
    small = write_animation(tmp_path / "c.gif", [[(V, F)], [(V * 1.1, F)]], fps=5, size=(40, 40), max_faces=100)
    assert full["faces_per_frame"] == len(F)
    assert 0.4 * len(F) < culled["faces_per_frame"] < 0.6 * len(F)
    assert small["faces_per_frame"] <= 100
    keep, Fd = decimation(V, F, 100)
    assert len(Fd) <= 100 and keep.min() >= 0 and keep.max() < len(V) and Fd.max() < len(keep)
    again = decimation(V, F, 100)
    assert np.array_equal(again[0], keep) and np.array_equal(again[1], Fd)


def test_bad_input_writes_nothing(tmp_path):
    V, F = sphere(0.1, 6)
    with pytest.raises(BadParameterError, match=".gif"):
        write_animation(tmp_path / "a.mp4", [[(V, F)]], fps=5)
    with pytest.raises(BadParameterError, match="no frames"):
        write_animation(tmp_path / "a.gif", [], fps=5)
    with pytest.raises(BadParameterError, match="fps"):
        write_animation(tmp_path / "a.gif", [[(V, F)]], fps=0)
    with pytest.raises(BadMeshError, match="frame 1 mesh 0"):
        write_animation(tmp_path / "a.gif", [[(V, F)], [(V, F + len(V))]], fps=5)
    with pytest.raises(BadParameterError, match="colour"):
        write_animation(tmp_path / "a.gif", [[(V, F, np.zeros(len(F) + 3))]], fps=5)
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "a.gif").write_bytes(b"keep")
    with pytest.raises(BadFileError, match="exists"):
        write_animation(tmp_path / "a.gif", [[(V, F)]], fps=5)
    assert (tmp_path / "a.gif").read_bytes() == b"keep"
    write_animation(tmp_path / "a.gif", [[(V, F)]], fps=5, overwrite=True, size=(32, 32))
    assert (tmp_path / "a.gif").read_bytes()[:6] == b"GIF89a"
