"""examples/python/perceive_and_fuse.py: on its synthetic path (no torch, no
data dir) it writes a reference-layout frame from the simulator, loads it,
and writes a PCA-coloured mesh PLY that a plain parser reads back; on a data
folder it uses the data's bounds; with the three tiny random-weight model
folders of tiny_models.py it runs DINOv2, Grounding DINO and SAM."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

import d3fields

SCRIPT = Path(__file__).resolve().parents[3] / "examples" / "python" / "perceive_and_fuse.py"

PLY_TYPES = {"float": "<f4", "uchar": "u1", "int": "<i4", "uint": "<u4"}


def read_ply_vertices(path: Path) -> Tuple[Dict[str, np.ndarray], int]:
    """Vertex properties of a binary little-endian PLY, and the face count."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0"
    props: List[Tuple[str, str]] = []
    n_vertices = n_faces = 0
    element = ""
    for line in header:
        parts = line.split()
        if parts[0] == "element":
            element = parts[1]
            if element == "vertex":
                n_vertices = int(parts[2])
            elif element == "face":
                n_faces = int(parts[2])
        elif parts[0] == "property" and element == "vertex":
            props.append((parts[2], PLY_TYPES[parts[1]]))
    vertices = np.frombuffer(data, dtype=np.dtype(props), count=n_vertices, offset=end)
    return {name: vertices[name] for name, _ in props}, n_faces


def test_synthetic_path_writes_a_pca_coloured_mesh(tmp_path: Path) -> None:
    out = tmp_path / "mesh.ply"
    workdir = tmp_path / "frame"
    r = subprocess.run(
        [sys.executable, str(SCRIPT), "--workdir", str(workdir), "--out", str(out), "--step", "0.01", "--channels", "8"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "synthetic descriptors" in r.stdout
    # The frame it wrote is in the reference layout and loads.
    layout = d3fields.ReferenceLayout(workdir)
    assert layout.num_cameras == 4 and layout.frames() == ["0"]
    # The mesh: many vertices on the table top, colours from a PCA of the
    # descriptors (several distinct colours, grey background).
    v, n_faces = read_ply_vertices(out)
    assert set(v) >= {"x", "y", "z", "red", "green", "blue"}
    n = len(v["x"])
    assert n > 1000 and n_faces > n
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1)
    assert np.isfinite(xyz).all()
    assert (xyz >= np.array([-0.35, -0.35, -0.02]) - 1e-6).all() and (xyz <= np.array([0.35, 0.35, 0.2]) + 1e-6).all()
    rgb = np.stack([v["red"], v["green"], v["blue"]], axis=1)
    colours = {tuple(c) for c in rgb}
    assert len(colours) > 50
    grey = (rgb[:, 0] == rgb[:, 1]) & (rgb[:, 1] == rgb[:, 2])
    assert 0 < grey.sum() < n  # background grey, objects coloured


def test_data_path_defaults_to_the_data_bounds(tmp_path: Path) -> None:
    data = tmp_path / "data"
    sim = d3fields.Sim(seed=1, objects=["box"])
    d3fields.write_reference_frame(data, "0", sim.views(channels=4, grid_rows=12, grid_cols=16))

    def run(*extra: str) -> Tuple[str, np.ndarray]:
        out = tmp_path / f"mesh{len(extra)}.ply"
        r = subprocess.run(
            [sys.executable, str(SCRIPT), "--data", str(data), "--out", str(out), "--step", "0.01", *extra],
            capture_output=True, text=True, timeout=300, cwd=tmp_path,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        v, _ = read_ply_vertices(out)
        return r.stdout, np.stack([v["x"], v["y"], v["z"]], axis=1)

    stdout, xyz = run()
    assert "bounds (the data)" in stdout and "colour stand-in" in stdout
    # The table reaches beyond the simulator's default box of the synthetic path.
    assert xyz[:, 0].min() < -0.35 or xyz[:, 0].max() > 0.35
    stdout, xyz = run("--bounds", "-0.2", "-0.2", "-0.02", "0.2", "0.2", "0.2")
    assert "bounds (given)" in stdout
    assert (np.abs(xyz[:, :2]) <= 0.2 + 1e-6).all()
    stdout, capped = run("--max-depth", "0.9")
    assert "bounds (the data)" in stdout and len(capped) > 100


def test_with_the_three_tiny_model_folders(tmp_path: Path, tiny_model_folders: Dict[str, Path]) -> None:
    """--dinov2 --detector --sam --prompt with the tests' tiny models: the
    views get 32-channel DINOv2 descriptors and the detector's instances
    (box threshold 0, so that the random weights give boxes)."""
    folders = tiny_model_folders
    out = tmp_path / "mesh.ply"
    r = subprocess.run(
        [
            sys.executable, str(SCRIPT), "--workdir", str(tmp_path / "frame"), "--out", str(out), "--step", "0.01",
            "--dinov2", str(folders["dinov2"]), "--detector", str(folders["detector"]), "--sam", str(folders["sam"]),
            "--prompt", "mug", "--prompt", "shoe", "--box-threshold", "0", "--text-threshold", "0",
        ],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "perception: descriptors Dinov2Features (32 channels), instances GroundedSam ['mug', 'shoe']" in r.stdout
    v, n_faces = read_ply_vertices(out)
    assert len(v["x"]) > 1000 and n_faces > len(v["x"])
    inst, _ = read_ply_vertices(tmp_path / "mesh_instances.ply")
    assert len(inst["x"]) == len(v["x"])
    np.testing.assert_array_equal(inst["x"], v["x"])
    colours = {tuple(c) for c in np.stack([inst["red"], inst["green"], inst["blue"]], axis=1)}
    assert len(colours) >= 2  # background and at least one instance


def pck_rows(stdout: str) -> Dict[str, List[float]]:
    """The --pck table: category (and mean) → [PCK@0.05, @0.1, @0.15]."""
    rows = {}
    for line in stdout.splitlines():
        words = line.split()
        if words and words[0] in ("box", "t_block", "mug", "shoe", "mean"):
            rows[words[0]] = [float(w.rstrip("%")) for w in words if w.endswith("%")]
    return rows


def test_pck_of_a_model_and_of_the_simulators_levels(tmp_path: Path, tiny_model_folders: Dict[str, Path]) -> None:
    """--pck prints the cross-instance PCK table: the tiny random DINOv2's
    (computed, no claim on its value), and the simulator's exact
    descriptors', which match nearly perfectly, against dinov2-like's."""
    def pck(*args: str) -> Dict[str, List[float]]:
        r = subprocess.run([sys.executable, str(SCRIPT), "--pck", "--pck-pairs", "1", *args],
                           capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
        rows = pck_rows(r.stdout)
        assert sorted(rows) == ["box", "mean", "mug", "shoe", "t_block"], r.stdout
        assert all(len(v) == 3 and all(0.0 <= x <= 100.0 for x in v) for v in rows.values()), r.stdout
        return rows

    model = pck("--dinov2", str(tiny_model_folders["dinov2"]))
    assert model["mean"][0] <= model["mean"][1] <= model["mean"][2]
    exact, dinov2_like = pck("--pck-level", "exact"), pck("--pck-level", "dinov2-like")
    assert exact["mean"][1] >= 90.0 and dinov2_like["mean"][1] < exact["mean"][1] - 20.0
