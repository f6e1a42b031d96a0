"""The occluding-contour (rim) model of the palm plane: stereo.outline_normals, rim_corrected, rim_refit."""

import math

import numpy as np

from blender_handar.stereo import (StereoRig, StereoSettings, fit_disparity_plane, outline_normals,
                                   plane_from_disparity, rim_corrected, rim_refit)
from blender_handar.commands.bench import ideal_rig


def _rig():
    return StereoRig(ideal_rig(), rectified_input=True)


def _tilted_slab(rig, tilt_deg=35.0, rho=0.009, z=0.4, half_w=0.045, half_h=0.05, n_side=40):
    """Outline samples of a flat slab (mid-plane through (0, 0, z), turned ``tilt_deg`` about the camera's y axis)
    whose edges are half-cylinders of radius ``rho``: each sample is where the view ray grazes the rounding.
    Returns (samples (k, 3) u v d, outward 2D normals (k, 2), the mid-plane (point, normal), the edge points)."""
    t = math.radians(tilt_deg)
    ex, ey = np.array([math.cos(t), 0.0, math.sin(t)]), np.array([0.0, 1.0, 0.0])
    n = np.cross(ex, ey)                       # the slab's normal (towards -z: facing the camera)
    c = np.array([0.0, 0.0, z])
    pts, outward = [], []
    for side in (-1.0, 1.0):                   # the left and right edges (m = +-ex)
        for s in np.linspace(-half_h * 0.8, half_h * 0.8, n_side):
            pts.append(c + side * half_w * ex + s * ey)
            outward.append(side * ex)
    for side in (-1.0, 1.0):                   # the top and bottom edges (m = +-ey)
        for s in np.linspace(-half_w * 0.8, half_w * 0.8, n_side):
            pts.append(c + s * ex + side * half_h * ey)
            outward.append(side * ey)
    E, M = np.array(pts), np.array(outward)
    X = []
    for e, m in zip(E, M):
        w = e / np.linalg.norm(e)
        cphi, sphi = float(n @ w), -float(m @ w)
        if cphi < 0:
            cphi, sphi = -cphi, -sphi
        h = math.hypot(cphi, sphi)
        X.append(e + rho * (cphi / h * m + sphi / h * n))
    X = np.array(X)
    uv = rig.project(X)
    d = rig.f * rig.B / X[:, 2] + rig.disparity_offset()
    # outward directions in the image: project a small step along m
    uv2 = rig.project(E + 0.002 * M)
    uv1 = rig.project(E)
    m2 = uv2 - uv1
    m2 /= np.linalg.norm(m2, axis=1, keepdims=True)
    return np.column_stack([uv, d]), m2, (c, n), E


def _angle(a, b):
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))))))


def test_rim_corrected_puts_grazing_outline_samples_on_the_mid_plane():
    rig = _rig()
    samples, m2, (c, n), E = _tilted_slab(rig)
    X = rig.triangulate(samples[:, :2], samples[:, 2])
    before = np.abs((X - c) @ n)
    assert before.max() > 0.004            # the tilted rims lie up to ~5 mm off the mid-plane
    fixed = rim_corrected(rig, samples, m2, (c, n), 0.009)
    Xf = rig.triangulate(fixed[:, :2], fixed[:, 2])
    assert np.abs((Xf - c) @ n).max() < 5e-4   # (first order: w and m are taken at the sample, not the edge)
    assert np.abs(Xf - E).max() < 1e-3    # and on the edge line itself
    # zero normals (no outline nearby) leave a sample as it was
    same = rim_corrected(rig, samples[:3], np.zeros((3, 2)), (c, n), 0.009)
    assert np.allclose(same, samples[:3])


def test_outline_plane_is_turned_towards_the_camera_and_rim_refit_turns_it_back():
    rig = _rig()
    samples, m2, (c, n), E = _tilted_slab(rig, tilt_deg=35.0)
    fit = fit_disparity_plane(samples, 0.6, irls=5.0)
    raw = plane_from_disparity(rig, fit[0])
    assert _angle(raw[1], n) > 3.0          # the bias the model is about
    # the contour that the samples lie on: the slab's outline as the left view shows it
    cnt = samples[:, :2]
    order = np.argsort(np.arctan2(cnt[:, 1] - cnt[:, 1].mean(), cnt[:, 0] - cnt[:, 0].mean()))
    settings = StereoSettings(rim_radius_m=0.009)
    out = rim_refit(rig, samples, len(samples), cnt[order], fit, settings, irls=5.0)
    fixed = plane_from_disparity(rig, out[0])
    assert _angle(fixed[1], n) < 1.0
    # off (the default): the fit is returned as it was
    assert rim_refit(rig, samples, len(samples), cnt[order], fit, StereoSettings(), irls=5.0) is fit


def test_outline_normals_point_outwards():
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = np.column_stack([320 + 60 * np.cos(t), 240 + 60 * np.sin(t)])
    pts = np.column_stack([320 + 57 * np.cos(t[::10]), 240 + 57 * np.sin(t[::10])])   # just inside
    nr = outline_normals(circle, pts)
    radial = np.column_stack([np.cos(t[::10]), np.sin(t[::10])])
    assert np.all(np.einsum("ij,ij->i", nr, radial) > 0.97)
