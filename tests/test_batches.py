"""Batched drawing (one indirect multi-draw per program, culling and texture) against one draw per
object: the same pixels on mixed scenes, culling that keeps everything visible, cube maps culled face by face."""
from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from PIL import Image

from helpers import snapping_slack
from mre_graph.render.batches import visible_instances
from mre_graph.render.scene import InstanceArrays
from mre_graph.session import Session

SHADERS = ("Constant_MRT", "PhongDirectional_MRT", "PhongDirectional_MRT_VSM")


def textures(folder, count=2):
    names = []
    for k in range(count):
        rng = np.random.default_rng(100 + k)
        Image.fromarray(rng.integers(0, 256, (8 + 8 * k, 16, 3), dtype=np.uint8)).save(folder / f"tex{k}.png")
        names.append(f"tex{k}.png")
    return names


def mixed_objects(rng, count, texture_names) -> list[dict]:
    """Random objects: every primitive, shaders, materials, textures, instance spreads, mirroring
    (negative) and non-uniform scales, face culling, double-sided lighting."""
    objects = [{"primitive": "plane", "size": [14, 0, 14], "color": [0.7, 0.7, 0.7], "shader": "PhongDirectional_MRT_VSM"}]
    for k in range(count):
        spec = {"primitive": str(rng.choice(["box", "sphere", "torus", "cylinder", "capsule"])),
                "segments": int(rng.integers(6, 20)),
                "shader": str(rng.choice(SHADERS)),
                "color": rng.uniform(0.1, 1, 3).round(3).tolist(),
                "specular": rng.uniform(0, 1, 3).round(3).tolist(),
                "power": round(float(rng.uniform(2, 80)), 2), "gi": float(rng.choice([0.0, 1.0])),
                "cull": str(rng.choice(["back", "back", "front", "none"])), "double_sided": bool(rng.random() < 0.3)}
        n = int(rng.integers(1, 5))
        spec["translate"] = [[float(x), float(y), float(z)] for x, y, z in
                             zip(rng.uniform(-5, 5, n), rng.uniform(0.6, 3, n), rng.uniform(-5, 5, n))]
        spec["rotate"] = rng.uniform(-180, 180, (int(rng.integers(1, 3)), 3)).round(1).tolist()
        spec["scale"] = (rng.uniform(0.3, 1.2, (int(rng.integers(1, 3)), 3))
                         * rng.choice([-1, 1], (1, 3))).round(3).tolist()
        if rng.random() < 0.4:
            spec["texture"] = str(rng.choice(texture_names))
            spec["tex_scale"] = rng.uniform(0.5, 3, 2).round(2).tolist()
            spec["tex_rotate"] = round(float(rng.uniform(0, 90)), 1)
        objects.append(spec)
    return objects


def patch_text(objects, size=(96, 64), camera=None, extra_nodes="", extra_links="", shadow=True) -> str:
    camera = camera or {"position": [7, 6, 9], "target": [0, 1, 0], "fov": 50}
    body = {
        "mre": 1,
        "settings": {"size": list(size)},
        "nodes": {
            "cam": {"type": "Camera", **camera},
            "sun": {"type": "DirectionalLight", "direction": [-0.4, -1, -0.3]},
            "scene": {"type": "Scene", "objects": objects},
            # the draws are this file's subject: the hardware raster (auto picks compute on an H100)
            "front": {"type": "FillFront", "shader": "PhongDirectional_MRT", "background": [0.1, 0.2, 0.3, 1],
                      "raster": "hardware"},
        },
        "links": ["scene.scene -> front.scene", "cam.camera -> front.camera", "sun.light -> front.light"],
        "outputs": {"color": "front.color", "position": "front.position", "normal": "front.normal",
                    "depth": "front.depth"},
    }
    if shadow:
        body["nodes"]["shadowmap"] = {"type": "VSMShadowMap", "size": 128}
        body["links"] += ["scene.scene -> shadowmap.scene", "sun.light -> shadowmap.light",
                          "shadowmap.moments -> front.shadow"]
    return json.dumps(body)


def render_both(tmp_path, monkeypatch, text, outputs=None, plugins=()):
    """The patch rendered with batched draws and with one draw per object, and the batched stats."""
    results = {}
    for mode in ("1", "0"):
        monkeypatch.setenv("MRE_BATCHING", mode)
        with Session.from_text(text, base_dir=tmp_path, plugins=plugins) as s:
            results[mode] = s.render(outputs)
            if mode == "1":
                notes = s.stats.notes
    return results["1"], results["0"], notes


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_draws_equal_per_object_draws(tmp_path, gpu, monkeypatch, seed):
    rng = np.random.default_rng(seed)
    objects = mixed_objects(rng, 18, textures(tmp_path))
    batched, single, notes = render_both(tmp_path, monkeypatch, patch_text(objects))
    assert notes["front"]["draws"] == "batched" and notes["shadowmap"]["draws"] == "batched"
    for name in ("color", "position", "normal", "depth"):
        assert np.array_equal(batched[name], single[name]), name
    assert (batched["position"][..., 3] == 1).mean() > 0.3  # the scene fills the view


def test_objects_that_share_a_mesh_are_one_command(tmp_path, gpu, monkeypatch):
    """Sixty objects of three meshes, each its own transform, colour and material, under two
    shaders: one instanced command per shader and mesh (six), and the same pixels as one draw
    per object in scene order (no two objects meet at exactly equal depth)."""
    rng = np.random.default_rng(11)
    kinds = [{"primitive": "box", "size": [0.5, 0.5, 0.5]}, {"primitive": "sphere", "radius": 0.3, "segments": 10},
             {"primitive": "torus", "segments": 12}]
    objects = [{"primitive": "plane", "size": [14, 0, 14], "color": [0.7, 0.7, 0.7]}]
    for k in range(60):
        spec = dict(kinds[k % 3], shader=SHADERS[(k // 3) % 2], color=rng.uniform(0.1, 1, 3).round(3).tolist(),
                    power=round(float(rng.uniform(2, 80)), 2),
                    translate=[rng.uniform(-5, 5, 3).round(3).tolist() for _ in range(int(rng.integers(1, 3)))],
                    rotate=rng.uniform(-180, 180, 3).round(1).tolist())
        spec["translate"] = [[x, abs(y) * 0.4 + 0.5, z] for x, y, z in spec["translate"]]
        objects.append(spec)
    batched, single, notes = render_both(tmp_path, monkeypatch, patch_text(objects, shadow=False))
    assert notes["front"]["draws"] == "batched"
    assert notes["front"]["commands"] == 3 * 2 + 1  # the plane: its own mesh
    for name in ("color", "position", "normal", "depth"):
        assert np.array_equal(batched[name], single[name]), name


def test_culling_keeps_every_visible_object(tmp_path, gpu, monkeypatch):
    """Small spheres scattered just inside and just outside each side of the view frustum, and
    around its near and far planes: the culled frame equals the frame drawn without culling, and
    culling did drop some."""
    rng = np.random.default_rng(7)
    fov, aspect, near, far = 40.0, 96 / 64, 0.5, 30.0
    t = np.tan(np.radians(fov) / 2)
    points = []
    for _ in range(160):
        z = rng.uniform(near * 0.5, far * 1.1)
        side = rng.integers(4)
        edge = (t * aspect if side < 2 else t) * z
        offset = edge + rng.uniform(-0.3, 0.3)  # the sphere (radius 0.15) straddles the plane or nearly does
        x, y = (offset * (1 if side == 0 else -1), rng.uniform(-t, t) * z) if side < 2 else \
               (rng.uniform(-t, t) * aspect * z, offset * (1 if side == 2 else -1))
        points.append([x, y, -z])
    objects = [{"primitive": "sphere", "radius": 0.15, "segments": 8, "shader": "Constant_MRT",
                "color": [1, 0.5, 0.2], "translate": [[round(float(v), 4) for v in p] for p in points]}]
    camera = {"position": [0, 0, 0], "target": [0, 0, -1], "fov": fov, "near": near, "far": far}
    batched, single, notes = render_both(tmp_path, monkeypatch, patch_text(objects, camera=camera, shadow=False))
    assert notes["front"]["culled"] > 20
    assert (single["position"][..., 3] == 1).sum() > 50
    for name in ("color", "position", "depth"):
        assert np.array_equal(batched[name], single[name]), name


def test_visible_instances_at_the_frustum_planes():
    """The sphere test against float64 geometry: spheres touching a plane from outside by less than
    their radius are kept, spheres clear of it by more are dropped, for all six planes."""
    from mre_graph.render.transforms import perspective
    proj = perspective(60.0, 1.5, 1.0, 50.0)
    t = np.tan(np.radians(30.0))
    rng = np.random.default_rng(3)
    centres, radii, expect = [], [], []
    for _ in range(400):
        r = rng.uniform(0.05, 1.0)
        gap = rng.uniform(-0.9, 0.9) * r + rng.choice([-1, 1]) * r * 1.1  # clear of the plane, or cutting it
        z = rng.uniform(3, 40)
        plane = rng.integers(6)
        if plane < 4:
            k = 0 if plane < 2 else 1
            edge = np.array([1.5 * t if k == 0 else 0.0, t if k == 1 else 0.0, -1.0])
            edge[k] *= 1 if plane % 2 == 0 else -1
            normal = np.zeros(3)
            normal[k], normal[2] = (1 if plane % 2 == 0 else -1), (1.5 * t if k == 0 else t)
            normal /= np.linalg.norm(normal)  # the plane's outward normal
            centre = edge * z + normal * gap
        else:
            depth = 1.0 if plane == 4 else 50.0
            centre = np.array([0.0, 0.0, -depth]) + np.array([0, 0, 1 if plane == 4 else -1]) * gap
        centres.append(centre)
        radii.append(r)
        expect.append(gap < r)  # the sphere reaches the inside of that plane
    arrays = InstanceArrays(np.zeros((400, 4, 4)), np.zeros((400, 3, 3)), np.zeros((400, 17), "f4"),
                            np.array(centres), np.array(radii), np.zeros(1, int), np.array([400]))
    got = visible_instances(arrays, proj, np.zeros(3))
    assert np.array_equal(got, np.array(expect))


def test_shaders_that_do_not_batch_are_drawn_one_by_one(tmp_path, gpu, monkeypatch):
    """A material reading tTex in its fragment stage cannot take the per-instance material: its
    objects are drawn one by one beside the batches, with the same pixels."""
    shaders = tmp_path / "my_shaders"
    shaders.mkdir()
    (shaders / "TexFrag_MRT.glsl").write_text(textwrap.dedent("""\
        #include "front.glsl"
        #ifdef MRE_FRAGMENT
        void main() { mre_write(vec4(cAmb.rgb * (0.5 + 0.5 * tTex[0][0]), 1.0)); }
        #endif
        """))
    objects = mixed_objects(np.random.default_rng(5), 8, textures(tmp_path))
    objects[3]["shader"] = objects[5]["shader"] = "TexFrag_MRT"
    batched, single, notes = render_both(tmp_path, monkeypatch, patch_text(objects), plugins=[shaders])
    assert notes["front"]["draws"] == "batched, 2 object(s) one by one"
    for name in ("color", "position", "normal", "depth"):
        assert np.array_equal(batched[name], single[name]), name


def test_culled_cube_faces_equal_drawing_everything_into_every_face(tmp_path, gpu, monkeypatch):
    """A point light inside the scene: each face of the batched cube atlas draws only the objects
    its own frustum reaches (its tile as the viewport); the per-object path draws every object into
    every face. The same texels: culling dropped nothing a face sees."""
    objects = mixed_objects(np.random.default_rng(11), 10, textures(tmp_path))
    body = json.loads(patch_text(objects, shadow=False))
    body["nodes"]["lamp"] = {"type": "PointLight", "position": [0.3, 2.2, -0.4]}
    body["nodes"]["shadowmap"] = {"type": "VSMShadowMap", "size": 48, "guard": 3, "projection": "cube"}
    body["links"] += ["scene.scene -> shadowmap.scene", "lamp.light -> shadowmap.light"]
    body["outputs"] = {"moments": "shadowmap.moments"}
    batched, single, notes = render_both(tmp_path, monkeypatch, json.dumps(body))
    assert notes["shadowmap"]["draws"] == "batched"
    a, b = batched["moments"], single["moments"]
    assert a.shape == b.shape
    # the two paths compose the transforms differently: a vertex may snap to the neighbouring sub-pixel
    excess = np.abs(a - b).max(axis=-1) - snapping_slack(b)
    assert excess.max() < 1e-4, excess.max()
    assert (a[..., 0] < 1).mean() > 0.3  # the faces below the horizon see geometry


def test_a_change_to_one_object_rebuilds_that_object_only(tmp_path, gpu):
    """Scene: editing one object's pins (or its texture file on disk) makes a new SceneObject for
    it alone; the others keep theirs (serials, GPU meshes); every frame equals a fresh session's."""
    rng = np.random.default_rng(5)
    names = textures(tmp_path)
    objects = mixed_objects(rng, 12, names)
    objects[3]["texture"] = names[0]
    with Session.from_text(patch_text(objects), base_dir=tmp_path) as s:
        s.render("color")
        before = [o.serial for o in s.value("scene.scene")[0].objects]
        for step, edit in enumerate(("pins", "texture file", "pins back")):
            if edit == "texture file":
                Image.fromarray(np.full((8, 16, 3), 200 - 40 * step, np.uint8)).save(tmp_path / names[0])
                changed = {i for i, o in enumerate(objects) if o.get("texture") == names[0]}
            else:
                objects[5] = {**objects[5], "color": [0.9, 0.1, 0.1] if edit == "pins" else objects[5]["color"],
                              "translate": [[0.5 * step, 1.5, 0.0]]}
                s.set("scene.objects", objects)
                changed = {5}
            got = s.render("color")
            after = [o.serial for o in s.value("scene.scene")[0].objects]
            assert len(after) == len(before)
            assert {i for i, (a, b) in enumerate(zip(before, after)) if a != b} == changed, edit
            before = after
            with Session.from_text(patch_text(objects), base_dir=tmp_path) as fresh:
                np.testing.assert_array_equal(got, fresh.render("color"))


def test_a_moving_camera_keeps_the_batched_rows_right(tmp_path, gpu, monkeypatch):
    """One session, a camera that moves and turns, so that the origin changes every frame and
    objects (of one instance and of many) go in and out of view, wholly and in part: every frame
    equals one drawn object by object in a fresh session, and some frames culled some objects
    wholly and some in part."""
    rng = np.random.default_rng(9)
    objects = mixed_objects(rng, 14, textures(tmp_path))
    objects.append({"primitive": "sphere", "radius": 0.3, "segments": 8, "color": [0.9, 0.8, 0.2],
                    "translate": rng.uniform(-6, 6, (40, 3)).round(3).tolist()})
    cameras = [{"position": [float(9 * np.cos(a)), 2.5, float(9 * np.sin(a))], "target": [0, 1, 0],
                "fov": 35} for a in np.linspace(0, 2.5, 6)]
    cameras.append({"position": [0.5, 1.5, 0.5], "target": [4, 1, 4], "fov": 30})  # inside the scene
    monkeypatch.setenv("MRE_BATCHING", "1")
    culled = set()
    with Session.from_text(patch_text(objects, camera=cameras[0]), base_dir=tmp_path) as s:
        for camera in cameras:
            s.set("cam.position", camera["position"])
            s.set("cam.target", camera["target"])
            s.set("cam.fov", camera["fov"])
            got = s.render(["color", "position"])
            culled.add(s.stats.notes["front"]["culled"])
            monkeypatch.setenv("MRE_BATCHING", "0")
            with Session.from_text(patch_text(objects, camera=camera), base_dir=tmp_path) as fresh:
                want = fresh.render(["color", "position"])
            monkeypatch.setenv("MRE_BATCHING", "1")
            for name in ("color", "position"):
                assert np.array_equal(got[name], want[name]), (camera, name)
    assert len(culled) > 2 and max(culled) > 10
