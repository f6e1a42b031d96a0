"""Render a synthetic stereo session (a :class:`blender_handar.synth_plan.SessionPlan`) with Blender into a session
folder with ground truth. Hands (and the face-like distractor) are rendered with a transparent film, composited
over procedural backgrounds, optionally distorted with an OpenCV post-warp, and labelled with an exact per-pixel
mask from a flat-colour ID render (label 0 background, 1 left hand, 2 right hand, 3 distractor)."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .. import postures as P
from .. import synth_gt as G
from .. import synth_plan as SP
from ..fileio import JsonLinesWriter, write_json_atomic
from ..session import SessionWriter
from ..synth_backgrounds import make_background

ID_COLORS = {"left": (1.0, 0.0, 0.0, 1.0), "right": (0.0, 1.0, 0.0, 1.0), "distractor": (0.0, 0.0, 1.0, 1.0)}
LABELS = {"left": 1, "right": 2, "distractor": 3}


@contextlib.contextmanager
def _quiet_stdout():
    """Blender prints "Saved: ..." on fd 1 for every render; keep our stdout clean."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _labels_from_ids(img_bgra: np.ndarray) -> np.ndarray:
    b, g, r, a = (img_bgra[..., i].astype(np.int16) for i in range(4))
    lab = np.zeros(img_bgra.shape[:2], np.uint8)
    on = a > 127
    lab[on & (r > 127) & (g < 128) & (b < 128)] = LABELS["left"]
    lab[on & (g > 127) & (r < 128) & (b < 128)] = LABELS["right"]
    lab[on & (b > 127) & (r < 128) & (g < 128)] = LABELS["distractor"]
    return lab


class Renderer:
    def __init__(self, plan: SP.SessionPlan, log=None):
        import bpy  # noqa: F401  (fail here, clearly, if bpy is missing)

        from . import hand_model as H
        from . import scene as S

        self.H, self.S = H, S
        self.plan = plan
        o = plan.options
        self.o = o
        self.log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self.cal = SP.rig(o)
        self.Kc, self.canvas, self.margin = SP.canvas_for(self.cal)
        self.scene = S.reset()
        S.configure_render(self.scene, o.engine, self.canvas, o.samples, o.seed)
        rng = np.random.default_rng(o.seed + 7)
        if o.engine != "workbench":
            S.add_lights(self.scene, rng, plan.frames[0].light.get("strength", 1.0))
        T = self.cal.T.ravel()
        self.cam_left = S.add_camera(self.scene, "cam_left", self.Kc, self.canvas, np.eye(4))
        self.cam_right = S.add_camera(self.scene, "cam_right", self.Kc, self.canvas, G.make_pose(self.cal.R, T))
        self.materials = {}
        self._colour_args, self._skin_now = {}, {}
        self._faces, self._world_verts = {}, {}
        self.hands = {}
        self.shapes = {}
        sides = sorted({h.side for f in plan.frames for h in f.hands})
        for side in sides:
            first = next(h for f in plan.frames for h in f.hands if h.side == side)
            skin_rgb = np.array(SP.SKIN_TONES[first.skin][1]) / 255.0
            sleeve_rgb = rng.uniform(0.05, 0.6, 3)
            skin = H.make_material(f"skin_{side}", skin_rgb, 0.55, 0.25, vertex_color=True)
            nail = H.make_material(f"nail_{side}", G.nail_colour(skin_rgb), 0.3, vertex_color=True)
            sleeve = H.make_material(f"sleeve_{side}", sleeve_rgb, 0.8, vertex_color=True)
            self.materials[side] = (skin, nail, sleeve)
            shape = G.HandShape(size=1.0)
            rest, faces, mats = G.hand_mesh(P.angles("open_spread"), shape, "right", plan.sleeves[side])
            if side == "left":
                rest = G.mirror_points(rest)
            v, faces, mats = G.hand_mesh(first.angles, G.HandShape(size=first.size), side, plan.sleeves[side])
            ob = H.create_hand_object(f"hand_{side}", v, faces, mats, [skin, nail, sleeve], subdiv=o.subdiv)
            ob.color = ID_COLORS[side]
            self.hands[side] = ob
            self._colour_args[side] = (rest, faces, mats, shape, sleeve_rgb)
            self._skin_now[side] = None
        self.face_objs = []
        if plan.face is not None:
            skin_i = int(rng.integers(len(SP.SKIN_TONES))) if o.skin is None else o.skin
            fs = H.make_material("face_skin", np.array(SP.SKIN_TONES[skin_i][1]) / 255.0, 0.6, 0.25, vertex_color=True)
            dark = H.make_material("face_dark", (0.08, 0.06, 0.05), 0.6, vertex_color=True)
            self.face_objs = S.add_face_distractor(self.scene, fs, dark, plan.face["center_m"], plan.face["scale"],
                                                   np.array(SP.SKIN_TONES[skin_i][1]) / 255.0)
            for ob in self.face_objs:
                ob.color = ID_COLORS["distractor"]
        self._bg_cache: dict = {}
        w, h = self.cal.image_size  # applied after the distortion warp, at the image size
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / float((w / 2) ** 2 + (h / 2) ** 2)
        self._vignette = (1.0 - 0.22 * r2).astype(np.float32)  # a webcam's light fall-off towards the corners
        self._maps = None
        if self.margin:
            ideal = SP.ideal_coords(self.cal.K1, self.cal.D1, self.cal.image_size)
            self._maps = (ideal[..., 0] + self.margin, ideal[..., 1] + self.margin)

    # --------------------------------------------------------------------------------------------- per frame
    def _background(self, index: int):
        if index in self._bg_cache:
            return self._bg_cache[index]
        kind, seed, depth = self.plan.backgrounds[index]
        W, H = self.canvas
        f = float(self.cal.K1[0, 0])
        shift = int(round(f * self.cal.baseline_m / depth))  # the wall is a plane at `depth`: stereo disparity
        if kind == "none":
            big = np.zeros((H, W + shift, 3), np.uint8)
        else:
            big = make_background(kind, (W + shift, H), np.random.default_rng(seed))
        pair = (big[:, :W].copy(), big[:, shift:shift + W].copy(), shift)
        self._bg_cache = {index: pair}
        return pair

    def _set_frame(self, fp: SP.FramePlan):
        present = {h.side: h for h in fp.hands if h.present}
        self._world_verts = {}
        for side, ob in self.hands.items():
            h = present.get(side)
            ob.hide_render = h is None
            if h is None:
                continue
            v, faces, _ = G.hand_mesh(h.angles, G.HandShape(size=h.size), side, self.plan.sleeves[side])
            self._faces[side] = faces
            self._world_verts[side] = G.transform(h.camera_from_palm, v)
            self.H.update_hand_object(ob, self._world_verts[side])
            if self._skin_now[side] != h.skin:  # per-vertex colours: back of hand, lighter palm, nails, sleeve
                skin_rgb = np.array(SP.SKIN_TONES[h.skin][1]) / 255.0
                rest, faces, mats, shape, sleeve_rgb = self._colour_args[side]
                self.H.set_vertex_colors(ob, G.vertex_colours(rest, faces, mats, shape, skin_rgb, sleeve_rgb))
                for mat, c in zip(self.materials[side], (skin_rgb, G.nail_colour(skin_rgb), sleeve_rgb)):
                    self.H.set_material_color(mat, c)
                self._skin_now[side] = h.skin
        for ob in self.face_objs:
            ob.hide_render = not fp.face_visible

    def _render_pair(self, tmp: str, fp: SP.FramePlan):
        S, sc, o = self.S, self.scene, self.o
        out = {}
        with _quiet_stdout():
            if o.engine == "workbench":
                S.set_workbench_beauty(sc, fp.light["studio"], fp.light["rotate_z"])
            for name, cam in (("left", self.cam_left), ("right", self.cam_right)):
                out[name] = S.render_to(sc, cam, os.path.join(tmp, f"beauty_{name}.png"))
            engine = sc.render.engine
            sc.render.engine = "BLENDER_WORKBENCH"
            S.set_workbench_ids(sc)
            for name, cam in (("left", self.cam_left), ("right", self.cam_right)):
                out["id_" + name] = S.render_to(sc, cam, os.path.join(tmp, f"id_{name}.png"))
            sc.render.engine = engine
        return out

    def _exposure(self, rgba, labels, fp) -> float:
        """Auto-exposure on the hands, like a webcam metering the subject: the gain that brings the median luma
        of the rendered hand pixels (left view) to the frame's target: ``target_y`` (125-175) for the lightest
        skin, 60 lower for the darkest, so skin tones stay distinct while dim studio lights do not make every
        hand dark."""
        hand = (rgba[..., 3] > 200) & ((labels == LABELS["left"]) | (labels == LABELS["right"]))
        if hand.sum() < 30:
            return 1.0
        b, g, r = (rgba[..., i][hand].astype(np.float32) for i in range(3))
        median = float(np.median(0.114 * b + 0.587 * g + 0.299 * r))
        skin = fp.hands[0].skin if fp.hands else 0
        target = fp.light.get("target_y", 150.0) - 60.0 * skin / (len(SP.SKIN_TONES) - 1)
        return float(np.clip(target / max(median, 1.0), 0.6, 2.2))

    def _finish(self, rgba, bg, labels, fp, frame, view, exposure: float = 1.0):
        import cv2

        o = self.o
        a = rgba[..., 3:4].astype(np.float32) / 255.0
        img = rgba[..., :3].astype(np.float32) * (a * exposure) + bg.astype(np.float32) * (1.0 - a)
        img *= fp.light["gain"]
        img *= np.array(fp.light["wb"], np.float32)[None, None, :]
        if self._maps is not None:
            img = cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            labels = cv2.remap(labels, self._maps[0], self._maps[1], cv2.INTER_NEAREST,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        img = cv2.GaussianBlur(img, (0, 0), 0.55)  # lens softness: CG edges are sharper than a camera's
        img *= self._vignette[..., None]
        if o.noise > 0:
            rng = np.random.default_rng([o.seed, frame, 0 if view == "left" else 1])
            img += rng.normal(0.0, o.noise, img.shape).astype(np.float32)
        return np.clip(img + 0.5, 0, 255).astype(np.uint8), labels

    # -------------------------------------------------------------------------------------------------- GT
    def _build_bvh(self):
        """Ray-cast trees of this frame's hand meshes (the distractor is always behind them)."""
        from mathutils.bvhtree import BVHTree

        self._bvh = [BVHTree.FromPolygons(v.tolist(), self._faces[side]) for side, v in self._world_verts.items()]

    def _occluded(self, origin, point, tol: float = 0.010) -> bool:
        """True if some surface lies between the camera centre ``origin`` and ``point`` (more than ``tol``
        before it): self-occlusion (fingertips inside a fist) or the other hand. The tolerance (about a
        fingertip's diameter) keeps a tip seen over its own rounded cap visible."""
        from mathutils import Vector

        d = np.asarray(point, np.float64) - origin
        dist = float(np.linalg.norm(d))
        o, dv = Vector(origin.tolist()), Vector((d / dist).tolist())
        for tree in self._bvh:
            hit = tree.ray_cast(o, dv, dist)
            if hit[0] is not None and hit[3] < dist - tol:
                return True
        return False

    def hand_record(self, h: SP.HandState, labels: dict, fp: SP.FramePlan) -> dict:
        cal = self.cal
        M = h.camera_from_palm
        shape = G.HandShape(size=h.size)
        pts = G.palm_points(h.angles, shape, h.side)
        centre = M[:3, 3]
        tips = G.transform(M, pts["fingertips"])
        ext = P.extended_from_angles(h.angles)
        W, H = cal.image_size
        rec = {
            "side": h.side, "role": h.role, "posture": P.gt_name(h.posture_key),
            "open_style": P.open_style(h.posture_key), "posture_key": h.posture_key,
            "transition": bool(h.posture_info["transition"]),
            "posture_from": P.gt_name(h.posture_info["from"]), "posture_to": P.gt_name(h.posture_info["to"]),
            "posture_blend": h.posture_info["blend"],
            "extended_fingers": int(sum(ext)), "extended": list(ext),
            "palm_center_m": G.r6(centre), "fingertips_m": G.r6(tips), "palm_normal": G.r6(M[:3, 2]),
            "camera_from_palm": G.r6(M), "palm_center_px": {}, "fingertips_px": {},
            "palm_center_px_ideal": {}, "fingertips_px_ideal": {},
            "fingertips_visible": {}, "palm_center_visible": {}, "bbox_px": {}, "area_px": {},
            "skin": int(h.skin), "skin_name": SP.SKIN_TONES[h.skin][0], "hand_size": round(h.size, 4),
            "palm_width_m": round(shape.palm_width_m, 5), "distance_m": round(float(np.linalg.norm(centre)), 5),
            "sleeve": bool(self.plan.sleeves[h.side]),
        }
        if h.role == "pointer":
            rec["grab_point_m"] = G.r6(G.transform(M, pts["grab_point"][None])[0])
        # skeleton joints, thumb first: thumb CMC, MCP, IP, tip; fingers MCP, PIP, DIP, tip (left camera frame)
        joints = np.vstack([G.transform(M, pts["joints"][f]) for f in P.FINGERS])
        rec["joints_m"] = G.r6(joints.reshape(5, 4, 3), 5)
        rec["joints_px"] = {}
        for view, (R, T, D) in (("left", (None, None, cal.D1)), ("right", (cal.R, cal.T, cal.D2))):
            uvj = G.project(joints, cal.K1 if view == "left" else cal.K2, D, R, T)
            rec["joints_px"][view] = G.r6(uvj.reshape(5, 4, 2), 2)
        allpts = np.vstack([centre[None], tips])
        visible = True
        for view, (R, T, D) in (("left", (None, None, cal.D1)), ("right", (cal.R, cal.T, cal.D2))):
            uv = G.project(allpts, cal.K1 if view == "left" else cal.K2, D, R, T)
            uvi = G.project(allpts, cal.K1 if view == "left" else cal.K2, np.zeros(5), R, T)
            rec["palm_center_px"][view] = G.r6(uv[0], 3)
            rec["fingertips_px"][view] = G.r6(uv[1:], 3)
            rec["palm_center_px_ideal"][view] = G.r6(uvi[0], 3)
            rec["fingertips_px_ideal"][view] = G.r6(uvi[1:], 3)
            lab = labels[view] == LABELS[h.side]
            area = int(lab.sum())
            rec["area_px"][view] = area
            if area:
                ys, xs = np.nonzero(lab)
                rec["bbox_px"][view] = [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]
            else:
                rec["bbox_px"][view] = None
            vis = []
            centre_cam = np.zeros(3) if view == "left" else -(cal.R.T @ cal.T.ravel())
            for (u, v), X in zip(uv, allpts):
                iu, iv = int(round(u)), int(round(v))
                ok = 0 <= iu < W and 0 <= iv < H
                if ok:  # on this hand's mask, and the first surface a ray from the camera meets
                    win = lab[max(iv - 2, 0):iv + 3, max(iu - 2, 0):iu + 3]
                    ok = bool(win.any()) and not self._occluded(centre_cam, X)
                vis.append(bool(ok))
            rec["palm_center_visible"][view] = vis[0]
            rec["fingertips_visible"][view] = vis[1:]
            inside = 0 <= uv[0, 0] < W and 0 <= uv[0, 1] < H
            visible = visible and inside and area >= max(50, int(0.0015 * W * H))
        rec["visible"] = bool(visible)
        return rec

    # ------------------------------------------------------------------------------------------------- run
    def run(self, out_dir: str | os.PathLike) -> dict:
        import cv2

        o, plan = self.o, self.plan
        out = Path(out_dir)
        extra = {"synthetic": {"generator": "handar synth", "preset": o.preset, "seed": o.seed, "engine": o.engine,
                               "baseline_m": o.baseline, "focal_px": o.focal, "distortion": list(o.distortion),
                               "hand_size": o.hand_size, "background": o.background, "skin": o.skin},
                 "ground_truth": "ground_truth.jsonl"}
        if o.masks:
            extra["masks"] = {"left": "masks/left/{:06d}.png", "right": "masks/right/{:06d}.png",
                              "labels": {"0": "background", "1": "left hand", "2": "right hand", "3": "distractor"}}
            (out / "masks" / "left").mkdir(parents=True, exist_ok=True)
            (out / "masks" / "right").mkdir(parents=True, exist_ok=True)
        if plan.scene is not None:
            extra["scene"] = "scene.json"
        writer = SessionWriter(out, self.cal, o.fps, o.image_format, o.jpeg_quality, extra=extra)
        if plan.scene is not None:
            write_json_atomic(out / "scene.json", plan.scene)
        gt = JsonLinesWriter(out / "ground_truth.jsonl")
        n = len(plan.frames)
        t0 = time.time()
        times = []
        try:
            with tempfile.TemporaryDirectory(prefix="handar_synth_") as tmp:
                for i, fp in enumerate(plan.frames):
                    ts = time.time()
                    self._set_frame(fp)
                    r = self._render_pair(tmp, fp)
                    bl, br, _ = self._background(fp.background)
                    imgs, labels = {}, {}
                    exposure = self._exposure(r["left"], _labels_from_ids(r["id_left"]), fp)
                    for view, bg in (("left", bl), ("right", br)):
                        lab = _labels_from_ids(r["id_" + view])
                        img, lab = self._finish(r[view], bg, lab, fp, i, view, exposure)
                        imgs[view], labels[view] = img, lab
                    writer.add(imgs["left"], imgs["right"])
                    if o.masks:
                        for view in ("left", "right"):
                            cv2.imwrite(str(out / "masks" / view / f"{i:06d}.png"), labels[view],
                                        [cv2.IMWRITE_PNG_COMPRESSION, 9])
                    self._build_bvh()
                    row = {"frame": i, "hands": [self.hand_record(h, labels, fp) for h in fp.hands if h.present],
                           "background": plan.backgrounds[fp.background][0],
                           "background_depth_m": plan.backgrounds[fp.background][2],
                           "face_distractor": bool(fp.face_visible), "light": fp.light["studio"]
                           if o.engine == "workbench" else o.engine}
                    if fp.objects:
                        row["objects_in_palm"] = {k: G.r6(v[:3, 3]) for k, v in fp.objects_in_palm.items()}
                        row["objects_m"] = {k: G.r6(v[:3, 3]) for k, v in fp.objects.items()}
                    gt.write(row)
                    times.append(time.time() - ts)
                    mean = float(np.mean(times))
                    self.log(f"synth: frame {i + 1}/{n}  {times[-1]:.2f} s  (mean {mean:.2f} s/frame, "
                             f"eta {mean * (n - i - 1):.0f} s)")
        finally:
            gt.close()
        writer.close()
        total = time.time() - t0
        return {"frames": n, "seconds": total, "s_per_frame": total / max(n, 1), "out": str(out)}


def render_session(options: SP.SynthOptions, log=None) -> dict:
    plan = SP.make_plan(options)
    return Renderer(plan, log).run(options.out)
