"""OccupancyGrid: rasterising shapes, the clearance field and ROS map_server files.

Every check compares against geometry computed here from first principles (signed distances of
the analytic shapes, hand-written image bytes), never against the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from PIL import Image

from deconav.errors import ConfigError, DecoNavError
from deconav.sim.grid import OccupancyGrid, load_map_server, rasterize, save_map_server

RES = 0.05
BOUNDS = (-1.3, 0.4, 2.7, 3.4)  # off-origin on purpose: 80 x 60 cells


def centres(bounds=BOUNDS, res=RES):
    """World coordinates of cell centres, built from the documented convention (row 0 = ymin)."""
    xmin, ymin, xmax, ymax = bounds
    cols = round((xmax - xmin) / res)
    rows = round((ymax - ymin) / res)
    xs = xmin + (np.arange(cols) + 0.5) * res
    ys = ymin + (np.arange(rows) + 0.5) * res
    return np.meshgrid(xs, ys)


# --------------------------------------------------------------------------------------------
# Analytic signed distances (negative inside)


def sd_rectangle(X, Y, center, size, angle_deg=0.0):
    a = math.radians(angle_deg)
    dx, dy = X - center[0], Y - center[1]
    lx = math.cos(a) * dx + math.sin(a) * dy  # into the rectangle's own frame
    ly = -math.sin(a) * dx + math.cos(a) * dy
    qx = np.abs(lx) - 0.5 * size[0]
    qy = np.abs(ly) - 0.5 * size[1]
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
    inside = np.minimum(np.maximum(qx, qy), 0.0)
    return outside + inside


def sd_circle(X, Y, center, radius):
    return np.hypot(X - center[0], Y - center[1]) - radius


def dist_segment(X, Y, a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((X - a[0]) * ab[0] + (Y - a[1]) * ab[1]) / (ab @ ab), 0.0, 1.0)
    return np.hypot(X - a[0] - t * ab[0], Y - a[1] - t * ab[1])


def sd_polygon(X, Y, pts):
    pts = np.asarray(pts, float)
    inside = np.zeros(X.shape, dtype=bool)
    dist = np.full(X.shape, np.inf)
    for i in range(len(pts)):
        (x0, y0), (x1, y1) = pts[i], pts[(i + 1) % len(pts)]
        dist = np.minimum(dist, dist_segment(X, Y, (x0, y0), (x1, y1)))
        crosses = (y0 > Y) != (y1 > Y)  # even-odd rule, horizontal ray to +x
        with np.errstate(divide="ignore", invalid="ignore"):
            xcross = x0 + (Y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (xcross > X)
    return np.where(inside, -dist, dist)


def sd_segment(X, Y, a, b, thickness):
    return dist_segment(X, Y, a, b) - 0.5 * thickness


L_SHAPE = [[0.0, 1.0], [2.0, 1.0], [2.0, 1.6], [0.7, 1.6], [0.7, 3.0], [0.0, 3.0]]

SHAPES = {
    "rectangle": (
        {"type": "rectangle", "center": [0.6, 1.9], "size": [1.4, 0.6]},
        lambda X, Y: sd_rectangle(X, Y, (0.6, 1.9), (1.4, 0.6)),
    ),
    "rotated-rectangle": (
        {"type": "rectangle", "center": [0.7, 1.8], "size": [2.0, 0.5], "angle": 30},
        lambda X, Y: sd_rectangle(X, Y, (0.7, 1.8), (2.0, 0.5), 30),
    ),
    "rotated-rectangle-90": (
        {"type": "rectangle", "center": [0.5, 1.9], "size": [2.0, 0.3], "angle": 90},
        lambda X, Y: sd_rectangle(X, Y, (0.5, 1.9), (0.3, 2.0)),  # now long along y
    ),
    "circle": (
        {"type": "circle", "center": [1.1, 2.0], "radius": 0.73},
        lambda X, Y: sd_circle(X, Y, (1.1, 2.0), 0.73),
    ),
    "polygon": (
        {"type": "polygon", "points": L_SHAPE},  # non-convex
        lambda X, Y: sd_polygon(X, Y, L_SHAPE),
    ),
    "segment": (
        {"type": "segment", "start": [-0.9, 0.8], "end": [2.2, 3.0], "thickness": 0.3},
        lambda X, Y: sd_segment(X, Y, (-0.9, 0.8), (2.2, 3.0), 0.3),
    ),
}


@pytest.mark.parametrize("name", list(SHAPES))
def test_rasterize_matches_analytic_shape(name):
    shape, sd = SHAPES[name]
    grid = rasterize(BOUNDS, RES, [shape])
    assert grid.shape == (60, 80)
    assert grid.resolution == RES
    assert grid.origin == pytest.approx(BOUNDS[:2])
    X, Y = centres()
    d = sd(X, Y)
    inside, outside = d < -RES, d > RES  # cells clearly on one side; one cell slack at the edge
    assert inside.sum() > 20 and outside.sum() > 20
    assert grid.occupied[inside].all(), f"{name}: interior cells left free"
    assert not grid.occupied[outside].any(), f"{name}: exterior cells marked occupied"
    # Every occupied cell is within one cell of the shape.
    assert (d[grid.occupied] <= RES).all()


def test_rasterize_is_union_of_shapes_and_row0_is_bottom():
    shapes = [SHAPES["circle"][0], SHAPES["segment"][0]]
    grid = rasterize(BOUNDS, RES, shapes)
    singles = [rasterize(BOUNDS, RES, [s]).occupied for s in shapes]
    np.testing.assert_array_equal(grid.occupied, singles[0] | singles[1])
    # A small square at the bottom-left corner of the bounds lands in row 0, col 0.
    corner = rasterize(
        BOUNDS, RES, [{"type": "rectangle", "center": [-1.25, 0.45], "size": [0.1, 0.1]}]
    )
    rows, cols = np.nonzero(corner.occupied)
    assert rows.max() <= 1 and cols.max() <= 1 and corner.occupied[0, 0]


@pytest.mark.parametrize("angle", [0.0, 17.0, 45.0, 71.0])
def test_thin_segment_has_no_gaps(angle):
    """A wall thinner than a cell is widened so it still separates the two sides."""
    a = math.radians(angle)
    start = [0.7 - 1.0 * math.cos(a), 1.9 - 1.0 * math.sin(a)]
    end = [0.7 + 1.0 * math.cos(a), 1.9 + 1.0 * math.sin(a)]
    shape = {"type": "segment", "start": start, "end": end, "thickness": 0.002}
    grid = rasterize(BOUNDS, RES, [shape])
    # Walking along the segment in sub-cell steps, every point is in or next to an occupied cell
    # (8-neighbourhood), so the occupied cells form one chain from end to end.
    from scipy import ndimage

    labels, count = ndimage.label(grid.occupied, structure=np.ones((3, 3)))
    assert count == 1
    X, Y = centres()
    assert (dist_segment(X, Y, start, end)[grid.occupied] <= RES).all()


def test_rasterize_area_close_to_analytic():
    shape = {"type": "circle", "center": [0.7, 1.9], "radius": 0.9}
    grid = rasterize(BOUNDS, RES, [shape])
    area = grid.occupied.sum() * RES**2
    assert area == pytest.approx(math.pi * 0.9**2, abs=2 * math.pi * 0.9 * RES)


@pytest.mark.parametrize(
    "shape",
    [
        {"type": "hexagon", "center": [0, 0]},
        {"type": "circle", "center": [0, 0], "radius": -1},
        {"type": "rectangle", "center": [0, 0], "size": [1.0]},
        {"type": "polygon", "points": [[0, 0], [1, 1]]},
        "not a mapping",
    ],
)
def test_rasterize_bad_shape_names_the_field(shape):
    with pytest.raises(ConfigError) as info:
        rasterize(BOUNDS, RES, [shape], source="site.yaml")
    assert "site.yaml" in str(info.value)
    assert "map.shapes[0]" in str(info.value)


# --------------------------------------------------------------------------------------------
# Clearance field


def test_clearance_matches_distance_to_rectangle():
    rect = {"type": "rectangle", "center": [0.6, 1.9], "size": [0.8, 0.5]}
    grid = rasterize(BOUNDS, RES, [rect])
    X, Y = centres()
    truth = np.maximum(sd_rectangle(X, Y, (0.6, 1.9), (0.8, 0.5)), 0.0)
    clear = grid.clearance
    assert clear.shape == grid.shape
    assert np.all(clear[grid.occupied] == 0.0)
    np.testing.assert_allclose(clear, truth, atol=RES)
    assert clear.max() > 1.5  # the far corner of the map really is far


def test_clearance_matches_distance_to_circle():
    grid = rasterize(BOUNDS, RES, [{"type": "circle", "center": [1.1, 2.0], "radius": 0.4}])
    X, Y = centres()
    truth = np.maximum(sd_circle(X, Y, (1.1, 2.0), 0.4), 0.0)
    np.testing.assert_allclose(grid.clearance, truth, atol=RES)


def test_inflated_and_framed():
    grid = rasterize(BOUNDS, RES, [{"type": "circle", "center": [1.1, 2.0], "radius": 0.4}])
    X, Y = centres()
    d = sd_circle(X, Y, (1.1, 2.0), 0.4)
    infl = grid.inflated(0.3)
    assert infl[d < 0.3 - RES].all()
    assert not infl[d > 0.3 + RES].any()
    framed = grid.framed()
    assert framed.shape == (grid.shape[0] + 2, grid.shape[1] + 2)
    assert framed.origin == pytest.approx((BOUNDS[0] - RES, BOUNDS[1] - RES))
    assert framed.occupied[0].all() and framed.occupied[-1].all()
    assert framed.occupied[:, 0].all() and framed.occupied[:, -1].all()
    np.testing.assert_array_equal(framed.occupied[1:-1, 1:-1], grid.occupied)


# --------------------------------------------------------------------------------------------
# map_server files


def test_save_load_round_trip(tmp_path):
    shapes = [SHAPES["polygon"][0], SHAPES["circle"][0]]
    grid = rasterize(BOUNDS, RES, shapes)
    path = save_map_server(grid, tmp_path / "floor.yaml")
    assert path == tmp_path / "floor.yaml"
    assert (tmp_path / "floor.pgm").is_file()
    back = load_map_server(path)
    np.testing.assert_array_equal(back.occupied, grid.occupied)
    assert back.resolution == pytest.approx(RES)
    assert back.origin == pytest.approx(BOUNDS[:2])
    # The saved image itself follows ROS: top row = highest y, occupied black.
    pixels = np.asarray(Image.open(tmp_path / "floor.pgm"))
    np.testing.assert_array_equal(pixels == 0, grid.occupied[::-1])


def write_pgm(path, pixels):
    """A binary PGM (P5) written byte by byte, independent of any image library."""
    pixels = np.asarray(pixels, dtype=np.uint8)
    h, w = pixels.shape
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + pixels.tobytes())


def write_yaml(path, **meta):
    path.write_text(yaml.safe_dump(meta))
    return path


def test_load_hand_made_pgm_flip_and_unknown(tmp_path):
    # 3 rows x 4 cols, top row first as in the file.
    pixels = [
        [0, 254, 254, 205],  # black at top-left, unknown grey at top-right
        [254, 128, 220, 254],  # 128 is unknown (p=0.498), 220 is free (p=0.137)
        [254, 254, 254, 100],  # 100 is unknown (p=0.61): occupied as well
    ]
    write_pgm(tmp_path / "m.pgm", pixels)
    yml = write_yaml(
        tmp_path / "m.yaml", image="m.pgm", resolution=0.1, origin=[-1.5, 2.0, 0.0], negate=0,
        occupied_thresh=0.65, free_thresh=0.196,
    )  # fmt: skip
    grid = load_map_server(yml)
    assert grid.shape == (3, 4)
    assert grid.resolution == pytest.approx(0.1)
    assert grid.origin == pytest.approx((-1.5, 2.0))
    expected = np.array(
        [
            [False, False, False, True],  # row 0 = bottom image row
            [False, True, False, False],
            [True, False, False, True],  # row 2 = top image row
        ]
    )
    np.testing.assert_array_equal(grid.occupied, expected)
    # The black pixel at the image's top-left is the cell at the highest y, lowest x.
    rows, cols = grid.shape
    assert grid.occupied[rows - 1, 0]
    row, col = grid.world_to_cell(-1.5 + 0.05, 2.0 + 0.3 - 0.05)
    assert (row, col) == (rows - 1, 0)


def test_load_png_with_negate(tmp_path):
    # negate=1: white means occupied, black means free.
    pixels = np.zeros((4, 5), dtype=np.uint8)
    pixels[0, 0] = 255  # top-left occupied
    pixels[3, 4] = 255  # bottom-right occupied
    pixels[1, 2] = 205  # p = 0.80 > occupied_thresh: occupied
    pixels[2, 2] = 100  # p = 0.39: unknown, occupied
    pixels[2, 3] = 30  # p = 0.12: free
    Image.fromarray(pixels, mode="L").save(tmp_path / "neg.png")
    yml = write_yaml(tmp_path / "neg.yaml", image="neg.png", resolution=0.05,
                     origin=[0.0, 0.0, 0.0], negate=1)  # fmt: skip
    grid = load_map_server(yml)
    expected = np.zeros((4, 5), dtype=bool)
    expected[3, 0] = expected[0, 4] = expected[2, 2] = expected[1, 2] = True
    np.testing.assert_array_equal(grid.occupied, expected)


def test_load_defaults_and_rgb_image(tmp_path):
    rgb = np.full((3, 3, 3), 254, dtype=np.uint8)
    rgb[0, 1] = (0, 0, 0)
    Image.fromarray(rgb, mode="RGB").save(tmp_path / "c.png")
    yml = write_yaml(tmp_path / "c.yaml", image="c.png", resolution=0.5)
    grid = load_map_server(yml)
    assert grid.origin == (0.0, 0.0)
    expected = np.zeros((3, 3), dtype=bool)
    expected[2, 1] = True
    np.testing.assert_array_equal(grid.occupied, expected)


# --------------------------------------------------------------------------------------------
# Bad map_server input: a DecoNavError naming the file and the field


def _good_image(tmp_path):
    write_pgm(tmp_path / "ok.pgm", np.full((3, 3), 254))


def _case_missing_image(tmp_path):
    return write_yaml(tmp_path / "floor.yaml", image="nothere.pgm", resolution=0.05), "image"


def _case_corrupt_image(tmp_path):
    (tmp_path / "x.pgm").write_bytes(b"\x00garbage\xff\xfe not an image at all" * 10)
    return write_yaml(tmp_path / "floor.yaml", image="x.pgm", resolution=0.05), "image"


def _case_truncated_pgm(tmp_path):
    (tmp_path / "x.pgm").write_bytes(b"P5\n40 40\n255\n" + b"\x00" * 17)
    return write_yaml(tmp_path / "floor.yaml", image="x.pgm", resolution=0.05), "image"


def _case_missing_resolution(tmp_path):
    _good_image(tmp_path)
    return write_yaml(tmp_path / "floor.yaml", image="ok.pgm", origin=[0, 0, 0]), "resolution"


def _case_bad_resolution(tmp_path):
    _good_image(tmp_path)
    return write_yaml(tmp_path / "floor.yaml", image="ok.pgm", resolution=-0.05), "resolution"


def _case_missing_image_key(tmp_path):
    return write_yaml(tmp_path / "floor.yaml", resolution=0.05), "image"


def _case_bad_origin(tmp_path):
    _good_image(tmp_path)
    return write_yaml(tmp_path / "floor.yaml", image="ok.pgm", resolution=0.05,
                      origin=["a", 0.0, 0.0]), "origin"  # fmt: skip


def _case_rotated_origin(tmp_path):
    _good_image(tmp_path)
    return write_yaml(tmp_path / "floor.yaml", image="ok.pgm", resolution=0.05,
                      origin=[0.0, 0.0, 0.5]), "origin"  # fmt: skip


def _case_bad_thresholds(tmp_path):
    _good_image(tmp_path)
    return write_yaml(tmp_path / "floor.yaml", image="ok.pgm", resolution=0.05,
                      occupied_thresh=0.1, free_thresh=0.5), "free_thresh"  # fmt: skip


BAD_CASES = {
    "missing-image-file": _case_missing_image,
    "corrupt-image": _case_corrupt_image,
    "truncated-pgm": _case_truncated_pgm,
    "missing-resolution": _case_missing_resolution,
    "negative-resolution": _case_bad_resolution,
    "missing-image-key": _case_missing_image_key,
    "bad-origin": _case_bad_origin,
    "rotated-origin": _case_rotated_origin,
    "bad-thresholds": _case_bad_thresholds,
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_map_server_input_names_file_and_field(tmp_path, case):
    yml, fieldname = BAD_CASES[case](tmp_path)
    with pytest.raises(DecoNavError) as info:
        load_map_server(yml)
    msg = str(info.value)
    assert "floor.yaml" in msg
    assert fieldname in msg
    assert "\n" not in msg  # one line, as the CLI prints it


def test_malformed_yaml(tmp_path):
    yml = tmp_path / "broken.yaml"
    yml.write_text("image: floor.pgm\nresolution: [0.05\norigin: {\n")
    with pytest.raises(DecoNavError) as info:
        load_map_server(yml)
    msg = str(info.value)
    assert "broken.yaml" in msg
    assert "YAML" in msg and "line" in msg


def test_yaml_that_is_not_a_mapping(tmp_path):
    yml = tmp_path / "list.yaml"
    yml.write_text("- image\n- resolution\n")
    with pytest.raises(DecoNavError, match="list.yaml"):
        load_map_server(yml)


def test_missing_yaml_file(tmp_path):
    with pytest.raises(DecoNavError, match="nowhere.yaml"):
        load_map_server(tmp_path / "nowhere.yaml")


@pytest.mark.parametrize(
    "field_value",
    [("negate", "yes"), ("occupied_thresh", "high"), ("free_thresh", "low"),
     ("origin", [0.0, 0.0, "north"])],
)  # fmt: skip
def test_non_numeric_optional_fields_give_config_error(tmp_path, field_value):
    name, value = field_value
    _good_image(tmp_path)
    yml = write_yaml(tmp_path / "floor.yaml", image="ok.pgm", resolution=0.05, **{name: value})
    with pytest.raises(DecoNavError) as info:
        load_map_server(yml)
    assert "floor.yaml" in str(info.value) and name in str(info.value)


def test_occupancy_grid_validates_arguments():
    with pytest.raises(ValueError):
        OccupancyGrid(np.zeros((1, 5), dtype=bool), 0.05)
    with pytest.raises(ValueError):
        OccupancyGrid(np.zeros((3, 3), dtype=bool), 0.0)
    empty = OccupancyGrid(np.zeros((3, 4), dtype=bool), 0.5, (1, 2))
    assert empty.extent == (1.0, 3.0, 2.0, 3.5)
    assert (empty.clearance > 100).all()  # nothing to hit
