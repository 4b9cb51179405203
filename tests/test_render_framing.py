"""Cameras that frame a point set (strandcap.render.framing): closed-form checks."""

import numpy as np
import pytest

from strandcap.render.framing import framing_cameras


def box_points():
    rng = np.random.default_rng(0)
    return rng.uniform([-20, -10, -5], [20, 10, 5], (4000, 3)) + np.array([100.0, 50.0, 0.0])


def framed_centre(pts):
    """What the cameras look at: the middle of the 0.5-99.5 percentile box."""
    return 0.5 * (np.percentile(pts, 0.5, axis=0) + np.percentile(pts, 99.5, axis=0))


def test_the_points_fill_the_picture_and_their_centre_is_its_centre():
    pts = box_points()
    cams = framing_cameras(pts, view_dir=(0, 0, 1), up=(0, 1, 0), azimuths_deg=(0, -40, 40), size=400)
    assert len(cams) == 3
    for i in range(3):
        uv, z = cams.project(pts, i)
        assert (z > 0).all()
        inside = ((uv >= 0) & (uv < 400)).all(1)
        assert inside.mean() > 0.99  # the 0.5-99.5 percentiles with a 15% margin
        span = np.ptp(uv[inside], axis=0).max()
        assert 300 < span < 400  # the points fill most of the picture
        centre, _ = cams.project(np.array([[100.0, 50.0, 0.0]]), i)
        assert np.allclose(centre[0], [200, 200], atol=8)


def test_the_first_camera_looks_along_view_dir_with_up_up():
    pts = box_points()
    cams = framing_cameras(pts, view_dir=(0, 0, 2), up=(0, 1, 0), azimuths_deg=(0, 90), size=400)
    eye = cams.centers[0] - framed_centre(pts)
    assert np.allclose(eye / np.linalg.norm(eye), [0, 0, 1], atol=1e-9)
    # world up is image up (OpenCV: image y points down)
    a, _ = cams.project(np.array([[100.0, 50.0, 0.0], [100.0, 55.0, 0.0]]), 0)
    assert a[1, 1] < a[0, 1] and abs(a[1, 0] - a[0, 0]) < 1e-6
    # a quarter turn about up looks from +x or -x
    side = cams.centers[1] - framed_centre(pts)
    assert abs(abs(side[0]) / np.linalg.norm(side) - 1) < 1e-9


def test_a_steep_view_is_tilted_to_the_elevation_limit():
    pts = box_points()
    down = np.array([0.0, -1.0, 0.3])  # roots under a chin face mostly down
    cams = framing_cameras(pts, view_dir=down, up=(0, 1, 0), azimuths_deg=(0,), max_elevation_deg=15)
    eye = cams.centers[0] - framed_centre(pts)
    elevation = np.degrees(np.arcsin(eye[1] / np.linalg.norm(eye)))
    assert elevation == pytest.approx(-15.0, abs=1e-6) and eye[2] > 0
    straight = framing_cameras(pts, view_dir=(0, 1, 0), up=(0, 1, 0), azimuths_deg=(0,))
    uv, z = straight.project(pts, 0)  # along up itself: another axis across the view is taken
    assert (z > 0).all() and np.isfinite(uv).all()


def test_point_colours_draw_higher_layers_on_top():
    from strandcap.core import Cameras, Strands
    from strandcap.core.cameras import look_at
    from strandcap.render.preview import render_preview

    # two segments crossing at the origin, seen from +z: red on layer 1 over blue on layer 0,
    # whichever comes first in the groom
    cams = Cameras(
        look_at((0, 0, 100), (0, 0, 0))[None],
        np.array([[[500.0, 0, 50], [0, 500.0, 50], [0, 0, 1]]]),
        [100],
        [100],
    )
    for first_red in (True, False):
        a = np.array([[-5.0, 0, 0], [5.0, 0, 0]])
        b = np.array([[0, -5.0, 0], [0, 5.0, 0]])
        polys = [a, b] if first_red else [b, a]
        colours = np.array([[1.0, 0, 0]] * 2 + [[0, 0, 1.0]] * 2)
        layers = np.array([1, 1, 0, 0])
        if not first_red:
            colours, layers = colours[::-1].copy(), layers[::-1].copy()
        img = render_preview(
            cams, 0, None, Strands.from_list(polys), point_colors=colours, point_layers=layers, line_width=3
        )
        centre = img[50, 50]
        assert centre[0] > 0.8 and centre[2] < 0.2, (first_red, centre)
        assert img[50, 80][0] > 0.5 or img[80, 50][0] > 0.5  # red is drawn at all
