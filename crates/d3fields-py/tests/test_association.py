"""associate: per-view labels of the rapier tabletop, randomly permuted per
view, are recovered up to one global permutation; errors name the argument."""

from __future__ import annotations

from typing import Dict

import numpy as np
import pytest

import d3fields


@pytest.fixture(scope="module")
def renders():
    sim = d3fields.Sim(seed=5, objects=["box", "mug", "shoe"])
    out = []
    for _, cam in sim.cameras[:4]:
        r = sim.render(cam, channels=4, grid_rows=6, grid_cols=8)
        out.append((cam, r["depth"], r["labels"]))
    return out


def test_permuted_labels_recovered(renders) -> None:
    rng = np.random.default_rng(0)
    segs = []
    for cam, depth, labels in renders:
        perm = np.concatenate([[0], 1 + rng.permutation(int(labels.max()) + 5)]).astype(np.uint16)
        segs.append((cam, depth, perm[labels]))
    out = d3fields.associate(segs)
    assert len(out) == len(renders)
    mapping: Dict[int, int] = {}
    agree = total = 0
    for (_, _, truth), got in zip(renders, out):
        assert got.shape == truth.shape and got.dtype == np.uint16
        np.testing.assert_array_equal(got[truth == 0], 0)
        for t in np.unique(truth[truth > 0]).tolist():
            values, counts = np.unique(got[truth == t], return_counts=True)
            best = int(values[np.argmax(counts)])
            assert mapping.setdefault(t, best) == best, f"instance {t} split across views"
            agree += int(counts.max())
            total += int(counts.sum())
    # One global permutation: distinct truths map to distinct consensus ids.
    assert len(set(mapping.values())) == len(mapping)
    assert agree / total > 0.999


def test_errors(renders) -> None:
    cam, depth, labels = renders[0]
    with pytest.raises(TypeError, match="segmentations"):
        d3fields.associate(3)
    with pytest.raises(TypeError, match=r"segmentations\[0\]"):
        d3fields.associate([(cam, depth)])
    with pytest.raises(TypeError, match=r"segmentations\[0\]\[0\]"):
        d3fields.associate([("cam", depth, labels)])
    with pytest.raises(ValueError, match=r"segmentations\[1\]\.depth` has shape \(2, 2\)"):
        d3fields.associate([(cam, depth, labels), (cam, np.zeros((2, 2)), labels)])
    with pytest.raises(TypeError, match=r"segmentations\[0\]\.labels"):
        d3fields.associate([(cam, depth, labels.astype(np.float32))])
    with pytest.raises(ValueError, match="voxel_m"):
        d3fields.associate([(cam, depth, labels)], voxel_m=0.0)
