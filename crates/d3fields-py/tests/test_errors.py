"""Every error path: wrong shapes / values -> ValueError, wrong dtypes or
types -> TypeError, each message naming the argument (and for shapes the
expected and actual shape). No Rust panic reaches Python."""

import re

import numpy as np
import pytest

import d3fields
from d3fields.synthetic import Tabletop, corner_cameras


def cam(h: int = 6, w: int = 8) -> d3fields.Camera:
    return d3fields.Camera(10.0, 10.0, (w - 1) / 2, (h - 1) / 2, w, h, np.eye(4))


def view(**kw) -> d3fields.View:
    args = dict(camera=cam(), depth=np.ones((6, 8)), features=np.zeros((3, 4, 2)), masks=np.zeros((6, 8), np.uint16))
    args.update(kw)
    return d3fields.View(**args)


def field() -> d3fields.Field:
    return d3fields.Field([view(color=np.zeros((6, 8, 3)))])


# --- Camera ------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, pattern",
    [
        ((0.0, 10.0, 3.5, 2.5, 8, 6), r"fx = 0"),
        ((10.0, -1.0, 3.5, 2.5, 8, 6), r"fy = -1"),
        ((10.0, 10.0, float("nan"), 2.5, 8, 6), r"cx = NaN"),
        ((10.0, 10.0, 3.5, 2.5, 0, 6), r"width = 0"),
        ((10.0, 10.0, 3.5, 2.5, 8, -6), r"`height`: must be a positive image size, got -6"),
    ],
)
def test_camera_bad_intrinsics(args, pattern) -> None:
    with pytest.raises(ValueError, match=pattern):
        d3fields.Camera(*args, np.eye(4))


def test_camera_nan_pose() -> None:
    pose = np.eye(4)
    pose[0, 3] = np.nan
    with pytest.raises(ValueError, match=r"invalid pose `world_to_camera`: non-finite"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, pose)


def test_camera_non_rigid_pose() -> None:
    with pytest.raises(ValueError, match=r"`world_to_camera`.*orthonormal"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, 2 * np.eye(4) - np.diag([0, 0, 0, 1.0]))
    bad_row = np.eye(4)
    bad_row[3, 0] = 1.0
    with pytest.raises(ValueError, match=r"last row"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, bad_row)
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match=r"reflection"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, reflection)


def test_camera_pose_shape_and_dtype() -> None:
    with pytest.raises(ValueError, match=re.escape("`world_to_camera` has shape (3, 4), expected (4, 4)")):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, np.eye(4)[:3])
    with pytest.raises(TypeError, match=r"`world_to_camera` has dtype complex128, expected float64"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, np.eye(4, dtype=complex))
    with pytest.raises(TypeError, match=r"`world_to_camera` has dtype <U1"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, [["a"] * 4] * 4)
    with pytest.raises(TypeError, match=r"`world_to_camera` has dtype object"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, None)
    with pytest.raises(TypeError, match=r"`world_to_camera`: expected an array-like of numbers"):
        d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, [[1, 2], [3]])


def test_camera_look_at_degenerate() -> None:
    with pytest.raises(ValueError, match=r"`target`"):
        d3fields.Camera.look_at(10.0, 10.0, 3.5, 2.5, 8, 6, eye=[1, 0, 0], target=[1, 0, 0])
    with pytest.raises(ValueError, match=r"`up`"):
        d3fields.Camera.look_at(10.0, 10.0, 3.5, 2.5, 8, 6, eye=[0, 0, 1], target=[0, 0, 0])
    with pytest.raises(ValueError, match=re.escape("`eye` has shape (2,), expected (3,)")):
        d3fields.Camera.look_at(10.0, 10.0, 3.5, 2.5, 8, 6, eye=[0, 1], target=[0, 0, 0])


def test_project_shape() -> None:
    with pytest.raises(ValueError, match=re.escape("`points` has shape (3,), expected (N, 3)")):
        cam().project([1.0, 2.0, 3.0])


# --- View --------------------------------------------------------------------


def test_view_camera_type() -> None:
    with pytest.raises(TypeError, match=r"`camera`: expected a d3fields.Camera"):
        view(camera="cam")


def test_view_depth_shape() -> None:
    with pytest.raises(ValueError, match=re.escape("`depth` has shape (6, 7), expected (6, 8)")):
        view(depth=np.ones((6, 7)))
    with pytest.raises(ValueError, match=re.escape("`depth` has shape (48,), expected (6, 8)")):
        view(depth=np.ones(48))


def test_view_depth_dtype() -> None:
    with pytest.raises(TypeError, match=r"`depth` has dtype bool, expected float32"):
        view(depth=np.ones((6, 8), dtype=bool))
    with pytest.raises(TypeError, match=r"`depth` has dtype complex64"):
        view(depth=np.ones((6, 8), dtype=np.complex64))


def test_view_nan_depth_is_no_reading() -> None:
    depth = np.ones((6, 8))
    depth[0, 0] = np.nan
    assert np.isnan(view(depth=depth).depth[0, 0])


def test_view_features_shape_and_values() -> None:
    with pytest.raises(ValueError, match=re.escape("`features` has shape (3, 4), expected (h, w, C)")):
        view(features=np.zeros((3, 4)))
    with pytest.raises(ValueError, match=re.escape("`features` has shape (7, 4, 2), expected (h, w, C) with 1 ≤ h ≤ 6")):
        view(features=np.zeros((7, 4, 2)))
    with pytest.raises(ValueError, match=r"`features` has shape \(3, 4, 0\)"):
        view(features=np.zeros((3, 4, 0)))
    bad = np.zeros((3, 4, 2))
    bad[1, 2, 1] = np.inf
    with pytest.raises(ValueError, match=r"`features`: element 13 is not finite"):
        view(features=bad)


def test_view_masks_errors() -> None:
    with pytest.raises(TypeError, match=r"`masks` has dtype float64, expected an integer label image"):
        view(masks=np.zeros((6, 8)))
    with pytest.raises(ValueError, match=re.escape("`masks` has shape (6, 7), expected (6, 8)")):
        view(masks=np.zeros((6, 7), np.uint16))
    with pytest.raises(ValueError, match=r"`masks` has shape \(48,\), expected \(6, 8\) labels or \(h, w, M\)"):
        view(masks=np.zeros(48, np.uint16))
    with pytest.raises(ValueError, match=r"label 5 at element 0 is not below num_instances = 3"):
        view(masks=np.full((6, 8), 5, np.uint16), num_instances=3)
    neg = np.zeros((6, 8), np.int32)
    neg[0, 1] = -1
    with pytest.raises(ValueError, match=r"`masks`: label -1 at flat index 1 is outside 0..=65535"):
        view(masks=neg)
    with pytest.raises(ValueError, match=r"label 70000"):
        view(masks=np.full((6, 8), 70000))
    with pytest.raises(ValueError, match=r"`num_instances`: is 3 but `masks` has 2 channels"):
        view(masks=np.zeros((3, 4, 2)), num_instances=3)
    nanp = np.zeros((3, 4, 2))
    nanp[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"`masks`: element 0 is not finite"):
        view(masks=nanp)
    with pytest.raises(TypeError, match=r"`masks` has dtype bool"):
        view(masks=np.zeros((3, 4, 2), dtype=bool))


def test_view_color_errors() -> None:
    with pytest.raises(ValueError, match=re.escape("`color` has shape (6, 8), expected (6, 8, 3)")):
        view(color=np.zeros((6, 8)))
    bad = np.zeros((6, 8, 3))
    bad[2, 2, 2] = np.nan
    with pytest.raises(ValueError, match=r"`color`: element \d+ is not finite"):
        view(color=bad)


# --- Field -------------------------------------------------------------------


def test_field_construction_errors() -> None:
    with pytest.raises(ValueError, match=r"a field needs at least one view"):
        d3fields.Field([])
    with pytest.raises(TypeError, match=r"`views`: expected a sequence of d3fields.View"):
        d3fields.Field(3)
    with pytest.raises(TypeError, match=r"`views\[1\]`: expected a d3fields.View, got <class 'int'>"):
        d3fields.Field([view(), 1])
    with pytest.raises(ValueError, match=r"view 1: descriptor channels is 3, but view 0 has 2"):
        d3fields.Field([view(), view(features=np.zeros((3, 4, 3)))])
    with pytest.raises(ValueError, match=r"view 1: instance count is 3, but view 0 has 1"):
        d3fields.Field([view(), view(masks=np.full((6, 8), 2, np.uint16))])
    with pytest.raises(ValueError, match=r"view 1: colour presence"):
        d3fields.Field([view(), view(color=np.zeros((6, 8, 3)))])
    with pytest.raises(ValueError, match=r"view 1: descriptor storage is f16, but view 0 has f32"):
        d3fields.Field([view(), view(features=np.zeros((3, 4, 2), np.float16))])
    n = d3fields.MAX_VIEWS + 1
    with pytest.raises(ValueError, match=rf"`views`: at most {n - 1} views, got {n}"):
        d3fields.Field([view()] * n)
    with pytest.raises(ValueError, match=r"`mu`: must be positive and finite, got 0"):
        d3fields.Field([view()], mu=0.0)
    with pytest.raises(ValueError, match=r"`delta`: must be finite and ≥ 0"):
        d3fields.Field([view()], delta=-1.0)
    with pytest.raises(ValueError, match=r"`depth_interp`: expected \"nearest\" or \"bilinear\", got \"cubic\""):
        d3fields.Field([view()], depth_interp="cubic")
    with pytest.raises(ValueError, match=r"`simd`: expected None"):
        d3fields.Field([view()], simd="sse2")


def test_query_point_errors() -> None:
    f = field()
    with pytest.raises(ValueError, match=re.escape("`points` has shape (5, 2), expected (N, 3)")):
        f.query(np.zeros((5, 2)))
    with pytest.raises(ValueError, match=re.escape("`points` has shape (2, 3, 1), expected (N, 3)")):
        f.geometry(np.zeros((2, 3, 1)))
    pts = np.zeros((5, 3))
    pts[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"point 3: `points`: \[0.0, NaN, 0.0\] is not finite"):
        f.query(pts)
    with pytest.raises(ValueError, match=r"point 3"):
        f.geometry(pts)
    with pytest.raises(ValueError, match=r"point 3"):
        f.backward(pts)
    with pytest.raises(TypeError, match=r"`points` has dtype <U1"):
        f.query([["a", "b", "c"]])
    with pytest.raises(TypeError, match=r"`points` has dtype complex128"):
        f.query(np.zeros((2, 3), complex))


def test_query_colour_missing() -> None:
    with pytest.raises(ValueError, match=r"the views carry no colour"):
        d3fields.Field([view()]).query(np.zeros((1, 3)), color=True)


def test_query_indices_errors() -> None:
    f = field()
    with pytest.raises(ValueError, match=r"`indices`: index 7 at position 1 is out of range for 5 points"):
        f.query(np.zeros((5, 3)), indices=[0, 7])
    with pytest.raises(ValueError, match=r"`indices`: index -1 at position 0 is negative"):
        f.query(np.zeros((5, 3)), indices=[-1])
    with pytest.raises(TypeError, match=r"`indices` has dtype float64, expected int64"):
        f.query(np.zeros((5, 3)), indices=[0.5])
    with pytest.raises(ValueError, match=re.escape("`indices` has shape (1, 2), expected (K,)")):
        f.query(np.zeros((5, 3)), indices=[[0, 1]])


def test_backward_gradient_errors() -> None:
    f = field()
    pts = np.zeros((4, 3))
    with pytest.raises(ValueError, match=re.escape("`grad_d` has shape (3,), expected (4,)")):
        f.backward(pts, grad_d=np.ones(3))
    with pytest.raises(ValueError, match=re.escape("`grad_f` has shape (4, 3), expected (4, 2)")):
        f.backward(pts, grad_f=np.ones((4, 3)))
    with pytest.raises(ValueError, match=re.escape("`grad_p` has shape (4,), expected (4, 1)")):
        f.backward(pts, grad_p=np.ones(4))
    bad = np.ones(4)
    bad[2] = np.inf
    with pytest.raises(ValueError, match=r"`grad_d`: element 2 is not finite"):
        f.backward(pts, grad_d=bad)
    with pytest.raises(TypeError, match=r"`grad_f` has dtype bool"):
        f.backward(pts, grad_f=np.ones((4, 2), bool))


def test_grid_errors() -> None:
    f = field()
    with pytest.raises(ValueError, match=r"`step`: must be positive and finite, got 0"):
        f.grid([[0, 0, 0], [1, 1, 1]], 0.0)
    with pytest.raises(ValueError, match=re.escape("`bounds` has shape (3, 2), expected (2, 3)")):
        d3fields.Grid(np.zeros((3, 2)), 0.1)
    with pytest.raises(ValueError, match=r"`bounds`: axis 2: need finite min < max"):
        d3fields.Grid([[0, 0, 1], [1, 1, 1]], 0.1)
    with pytest.raises(ValueError, match=r"`step`: axis 0 would have"):
        d3fields.Grid([[0, 0, 0], [100, 1, 1]], 1e-4)


# --- synthetic ---------------------------------------------------------------


def test_synthetic_errors_are_value_errors_not_panics() -> None:
    with pytest.raises(ValueError):
        Tabletop(0, 1).render(corner_cameras(8, 6, 8.0, 0.8, 0.6)[0])
    with pytest.raises(ValueError, match=r"invalid intrinsics: f"):
        corner_cameras(8, 6, 0.0, 0.8, 0.6)
    with pytest.raises(TypeError, match=r"`camera`"):
        Tabletop().render("camera")
    with pytest.raises(ValueError, match=r"`direction`"):
        Tabletop().cast([0, 0, 1], [0, 0, 0])


def test_huge_grids_raise_instead_of_aborting() -> None:
    # ~9e4 nodes per axis: more than the 2^28 nodes a dense grid may have.
    huge = ([[0, 0, 0], [1, 1, 1]], 1.1e-5)
    with pytest.raises(ValueError, match=r"`step`: a dense grid .* nodes, more than 268435456"):
        d3fields.Grid(*huge)
    with pytest.raises(ValueError, match=r"`step`: a dense grid"):
        field().grid(*huge)
    with pytest.raises(ValueError, match=r"`step`: a dense grid"):
        field().mesh(*huge, dense=True)


# --- no panic reaches Python -------------------------------------------------

BAD_VALUES = [
    None,
    "x",
    [],
    [[1, 2], [3]],
    np.zeros(0),
    np.zeros((0, 3)),
    np.zeros((2, 3), complex),
    np.full((2, 3), np.nan),
    np.full((4, 4), np.inf),
    np.zeros((3, 3, 3)),
    np.zeros((6, 8, 0)),
    np.ones((2, 3), bool),
    -1,
    0,
    1e30,
    float("nan"),
]


def calls():
    v = view(color=np.zeros((6, 8, 3)))
    f = d3fields.Field([v])
    pts = np.zeros((4, 3))
    scene = Tabletop(2, 0)
    kp = d3fields.Keypoints(1, pts, np.zeros((4, 2)))
    goal = d3fields.GoalImage(np.zeros((2, 2, 2)), 8, 6)
    cost = d3fields.GoalCost(4, [(cam(), [0], [[0.0, 0.0]], [1.0])])
    return [
        (lambda a: d3fields.Camera(10.0, 10.0, 3.5, 2.5, 8, 6, a)),
        (lambda a: d3fields.Camera(a, 10.0, 3.5, 2.5, 8, 6, np.eye(4))),
        (lambda a: d3fields.Camera.look_at(10.0, 10.0, 3.5, 2.5, 8, 6, a, [0, 0, 0])),
        (lambda a: view(depth=a)),
        (lambda a: view(features=a)),
        (lambda a: view(masks=a)),
        (lambda a: view(color=a)),
        (lambda a: view(num_instances=a)),
        (lambda a: d3fields.Field(a)),
        (lambda a: d3fields.Field([v], mu=a)),
        (lambda a: d3fields.Field([v], delta=a)),
        (lambda a: f.geometry(a)),
        (lambda a: f.query(a, color=True)),
        (lambda a: f.query(pts, indices=a)),
        (lambda a: f.backward(pts, grad_d=a)),
        (lambda a: f.backward(pts, grad_f=a)),
        (lambda a: f.backward(pts, grad_p=a)),
        (lambda a: f.reference(a)),
        (lambda a: f.grid(a, 0.1)),
        (lambda a: f.grid([[0, 0, 0], [1, 1, 1]], a)),
        (lambda a: d3fields.Grid(a, 0.1)),
        (lambda a: Tabletop(a)),
        (lambda a: scene.render(cam(), grid_rows=a)),
        (lambda a: scene.descriptor(a)),
        (lambda a: scene.cast(a, [0, 0, -1])),
        (lambda a: scene.with_motion(0, a, [0, 0, 0])),
        (lambda a: scene.with_motion(a, 0.0, [0, 0, 0])),
        (lambda a: scene.object_to_world(0, a)),
        (lambda a: corner_cameras(8, 6, a)),
        (lambda a: d3fields.sample_keypoints(f, 1, a)),
        (lambda a: d3fields.sample_keypoints(f, a, [[0, 0, 0], [1, 1, 1]])),
        (lambda a: d3fields.farthest_point_sampling(a, 3)),
        (lambda a: d3fields.Keypoints(1, a, np.zeros((4, 2)))),
        (lambda a: d3fields.Tracker(lr=a).add(kp)),
        (lambda a: d3fields.Tracker().points(a)),
        (lambda a: d3fields.GoalImage(a, 8, 6)),
        (lambda a: d3fields.GoalImage(np.zeros((2, 2, 2)), 8, 6, a)),
        (lambda a: d3fields.goal_correspondence(goal, a)),
        (lambda a: d3fields.goal_correspondence(goal, np.zeros((1, 2)), scale=a)),
        (lambda a: d3fields.GoalCost(4, a)),
        (lambda a: d3fields.GoalCost(4, [(cam(), [0], a, [1.0])])),
        (lambda a: cost.cost(a)),
        (lambda a: cost.cost_and_gradient(a)),
        (lambda a: cost.cost_batch(a)),
    ]


def test_bad_inputs_raise_python_errors_never_panics() -> None:
    """Every call with every bad value either works or raises ValueError,
    TypeError or OverflowError (negative ints for sizes; the traceback note
    names the argument) — never PanicException or RuntimeError."""
    allowed = (ValueError, TypeError, OverflowError)
    failures = []
    for k, call in enumerate(calls()):
        for value in BAD_VALUES:
            try:
                call(value)
            except allowed:
                pass
            except BaseException as e:  # PanicException derives from BaseException
                failures.append(f"call {k} with {value!r}: {type(e).__name__}: {e}")
    assert not failures, "\n".join(failures)
