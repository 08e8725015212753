"""The persistent mesh cache: hits equal fresh loads, every input of a load is in the key,
broken entries and unusable folders never fail a load, the folder stays under its bound."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import PIL.Image
import pytest
import trimesh

from helpers import rng
from mre_graph.render import mesh_cache
from mre_graph.render.geometry import CREASE_DEGREES, MeshData, MeshFileError
from mre_graph.render.mesh_files import load_mesh_file
from mre_graph.render.mesh_cache import cache_dir, cached_meshes, entry_key

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("MRE_CACHE_DIR", str(folder))
    monkeypatch.delenv("MRE_CACHE_MAX_BYTES", raising=False)
    return folder


class Counting:
    """A build that counts its calls and loads the file with the cache bypassed."""

    def __init__(self, path: Path, crease: float = CREASE_DEGREES):
        self.path, self.crease, self.calls = path, crease, 0

    def __call__(self) -> list[MeshData]:
        self.calls += 1
        return fresh(self.path, self.crease)


def fresh(path: Path, crease: float = CREASE_DEGREES) -> list[MeshData]:
    before = os.environ.get("MRE_CACHE_DIR")
    os.environ["MRE_CACHE_DIR"] = "off"
    try:
        return load_mesh_file(path, crease)
    finally:
        if before is None:
            del os.environ["MRE_CACHE_DIR"]
        else:
            os.environ["MRE_CACHE_DIR"] = before


def refuse() -> list[MeshData]:
    raise AssertionError("a hit must not build")


def entries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.npz")) if folder.is_dir() else []


def assert_same(got: list[MeshData], want: list[MeshData]) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want):
        for field in ("positions", "normals", "uvs", "faces"):
            x, y = getattr(a, field), getattr(b, field)
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), field
        assert a.name == b.name and a.color == b.color
        for field in ("colors", "tangents", "uvs1"):
            x, y = getattr(a, field), getattr(b, field)
            assert (x is None) == (y is None) and (x is None or np.array_equal(x, y)), field
        assert (a.texture is None) == (b.texture is None)
        if a.texture is not None:
            assert a.texture.dtype == b.texture.dtype and np.array_equal(a.texture, b.texture)
        assert a.samplers == b.samplers and a.map_uvs == b.map_uvs
        assert (a.pbr is None) == (b.pbr is None)
        if a.pbr is not None:
            assert np.array_equal(a.pbr.factors, b.pbr.factors)
            for name in a.pbr.MAPS:
                x, y = getattr(a.pbr, name), getattr(b.pbr, name)
                assert (x is None) == (y is None) and (x is None or np.array_equal(x, y)), name


def textured_sphere() -> trimesh.Trimesh:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    image = PIL.Image.fromarray((rng(0).random((8, 8, 4)) * 255).astype(np.uint8))
    material = trimesh.visual.material.PBRMaterial(baseColorFactor=[0.5, 0.25, 1.0, 1.0], baseColorTexture=image,
                                                   metallicFactor=0.25, roughnessFactor=0.75,
                                                   metallicRoughnessTexture=image, emissiveFactor=[0.1, 0.2, 0.3],
                                                   normalTexture=image)
    sphere.visual = trimesh.visual.TextureVisuals(uv=rng(1).random((len(sphere.vertices), 2)), material=material)
    return sphere


def scene() -> trimesh.Scene:
    """Three meshes: a plain box (moved), a textured sphere, a coloured torus."""
    torus = trimesh.creation.torus(1.0, 0.3)
    torus.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(baseColorFactor=[1.0, 0.0, 0.0, 1.0]))
    out = trimesh.Scene()
    out.add_geometry(trimesh.creation.box(), node_name="box",
                     transform=trimesh.transformations.translation_matrix([2, 0, 0]))
    out.add_geometry(textured_sphere(), node_name="sphere")
    out.add_geometry(torus, node_name="torus")
    return out


def write_glb(path: Path) -> Path:
    path.write_bytes(trimesh.exchange.gltf.export_glb(scene(), include_normals=False))
    return path


def write_stl(path: Path, mesh: trimesh.Trimesh | None = None) -> Path:
    path.write_bytes(trimesh.exchange.stl.export_stl(mesh or trimesh.creation.icosphere(subdivisions=1)))
    return path


def test_a_hit_equals_a_fresh_load(tmp_path, cache):
    glb = write_glb(tmp_path / "scene.glb")
    first = load_mesh_file(glb)
    assert len(entries(cache)) == 1
    hit = cached_meshes(glb, CREASE_DEGREES, refuse)
    want = fresh(glb)
    assert len(want) == 3 and {m.texture is not None for m in want} == {True, False}
    assert {m.color for m in want} >= {(1.0, 1.0, 1.0, 1.0), (1.0, 0.0, 0.0, 1.0)}  # no material: the spec's white
    mapped = [m for m in want if m.pbr is not None and m.pbr.normal_map is not None]
    assert len(mapped) == 1 and mapped[0].tangents.shape == (len(mapped[0].positions), 4)  # made from the uvs
    assert_same(first, want)
    assert_same(hit, want)
    assert_same(load_mesh_file(glb), want)


def test_vertex_colours_come_back_from_the_cache(tmp_path, cache):
    """A GLB with COLOR_0 (trimesh's exporter writes normalised bytes): the hit holds the same
    per-vertex colours as a fresh load, one RGBA row a vertex."""
    sphere = trimesh.creation.icosphere(subdivisions=1)
    sphere.visual = trimesh.visual.ColorVisuals(sphere, vertex_colors=np.c_[
        np.linspace(0, 255, len(sphere.vertices)), np.full(len(sphere.vertices), 128),
        np.full(len(sphere.vertices), 40), np.full(len(sphere.vertices), 255)].astype(np.uint8))
    glb = tmp_path / "coloured.glb"
    glb.write_bytes(trimesh.exchange.gltf.export_glb(trimesh.Scene(sphere)))
    want = fresh(glb)
    assert want[0].colors is not None and want[0].colors.shape == (len(want[0].positions), 4)
    assert want[0].colors[:, 0].max() - want[0].colors[:, 0].min() > 0.5
    load_mesh_file(glb)
    assert_same(cached_meshes(glb, CREASE_DEGREES, refuse), want)


def test_a_second_uv_set_and_the_maps_coordinates_come_back_from_the_cache(tmp_path, cache):
    """A glTF quad whose emissive map reads TEXCOORD_1 through a transform of its own and whose
    occlusion map has another on TEXCOORD_0: the hit holds the second set and each map's
    coordinates as a fresh load does."""
    from test_pbr import write_quad_gltf
    pixels = np.full((2, 2, 4), 255, np.uint8)
    path = write_quad_gltf(tmp_path / "q.gltf", {"emissiveFactor": [1, 1, 1]},
                           {"pbrMetallicRoughness.baseColorTexture": pixels, "emissiveTexture": pixels,
                            "occlusionTexture": pixels}, second_uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])
    doc = json.loads(path.read_text())
    doc["materials"][0]["emissiveTexture"].update(texCoord=1, extensions={"KHR_texture_transform": {"scale": [2, 3]}})
    doc["materials"][0]["occlusionTexture"]["extensions"] = {"KHR_texture_transform": {"offset": [0.5, 0]}}
    path.write_text(json.dumps(doc))
    want = fresh(path)
    assert want[0].uvs1 is not None and set(want[0].map_uvs) == {"texEmissive", "texOcclusion"}
    assert want[0].map_uvs["texEmissive"][0] == 1 and want[0].map_uvs["texOcclusion"][0] == 0
    load_mesh_file(path)
    assert_same(cached_meshes(path, CREASE_DEGREES, refuse), want)


@pytest.mark.parametrize("suffix", [".glb", ".stl", ".ply", ".obj"])
def test_the_second_load_does_not_build(tmp_path, cache, suffix):
    path = tmp_path / f"mesh{suffix}"
    if suffix == ".glb":
        write_glb(path)
    else:
        trimesh.creation.annulus(0.5, 1.0, 1.0).export(path)
    build = Counting(path)
    first = cached_meshes(path, CREASE_DEGREES, build)
    second = cached_meshes(path, CREASE_DEGREES, build)
    assert build.calls == 1
    assert_same(second, first)


def test_edited_content_misses_a_touched_file_hits(tmp_path, cache):
    stl = write_stl(tmp_path / "m.stl")
    build = Counting(stl)
    cached_meshes(stl, CREASE_DEGREES, build)
    stat = stl.stat()
    os.utime(stl, ns=(stat.st_atime_ns + 10**10, stat.st_mtime_ns + 10**10))  # same content, newer time
    cached_meshes(stl, CREASE_DEGREES, build)
    assert build.calls == 1
    moved = trimesh.creation.icosphere(subdivisions=1)
    moved.vertices[0] += 0.25
    write_stl(stl, moved)
    assert stl.stat().st_size == stat.st_size
    edited = cached_meshes(stl, CREASE_DEGREES, build)
    assert build.calls == 2
    assert_same(edited, fresh(stl))
    assert len(entries(cache)) == 2


def test_the_crease_angle_and_the_file_name_are_in_the_key(tmp_path, cache):
    stl = write_stl(tmp_path / "m.stl")
    flat, smooth = load_mesh_file(stl, 10.0), load_mesh_file(stl, 60.0)
    assert not np.allclose(flat[0].normals, smooth[0].normals)
    assert len(entries(cache)) == 2
    assert_same(cached_meshes(stl, 10.0, refuse), flat)
    assert_same(cached_meshes(stl, 60.0, refuse), smooth)
    copy = tmp_path / "copy.stl"
    copy.write_bytes(stl.read_bytes())
    assert load_mesh_file(copy, 10.0)[0].name == "copy.stl:0"  # mesh names come from the file name


def test_a_gltf_buffer_is_in_the_key(tmp_path, cache):
    folder = tmp_path / "model"
    folder.mkdir()
    for name, data in trimesh.exchange.gltf.export_gltf(scene(), include_normals=False).items():
        (folder / name).write_bytes(data)
    gltf = folder / "model.gltf"
    build = Counting(gltf)
    cached_meshes(gltf, CREASE_DEGREES, build)
    cached_meshes(gltf, CREASE_DEGREES, build)
    assert build.calls == 1
    buffers = sorted(folder.glob("*.bin"), key=lambda p: p.stat().st_size)
    box_positions = next(p for p in buffers if p.stat().st_size == 8 * 12)
    values = np.frombuffer(box_positions.read_bytes(), np.float32).copy()
    values[0] -= 0.25
    box_positions.write_bytes(values.tobytes())
    edited = cached_meshes(gltf, CREASE_DEGREES, build)
    assert build.calls == 2
    assert_same(edited, fresh(gltf))
    keys = {entry_key(gltf, 30.0)}
    box_positions.write_bytes(b"")
    keys.add(entry_key(gltf, 30.0))
    box_positions.unlink()
    keys.add(entry_key(gltf, 30.0))  # a missing buffer is not an empty one
    assert len(keys) == 3


def test_an_obj_material_and_its_texture_are_in_the_key(tmp_path, cache):
    sphere = textured_sphere()
    sphere.visual = trimesh.visual.TextureVisuals(uv=sphere.visual.uv, image=sphere.visual.material.baseColorTexture)
    text, files = trimesh.exchange.obj.export_obj(sphere, include_normals=False, include_texture=True,
                                                  return_texture=True, mtl_name="mat.mtl")
    obj = tmp_path / "ball.obj"
    obj.write_text(text)
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    assert "map_Kd material_0.png" in (tmp_path / "mat.mtl").read_text()
    build = Counting(obj)
    cached_meshes(obj, CREASE_DEGREES, build)
    cached_meshes(obj, CREASE_DEGREES, build)
    assert build.calls == 1
    mtl = tmp_path / "mat.mtl"
    mtl.write_text(mtl.read_text().replace("Kd 0.4", "Kd 0.9"))
    cached_meshes(obj, CREASE_DEGREES, build)
    assert build.calls == 2
    image = PIL.Image.fromarray(np.full((4, 4, 4), 200, np.uint8))
    image.save(tmp_path / "material_0.png")
    edited = cached_meshes(obj, CREASE_DEGREES, build)
    assert build.calls == 3
    assert_same(edited, fresh(obj))
    assert edited[0].texture is not None and np.all(edited[0].texture == 200)


@pytest.mark.parametrize("name, content", [
    ("odd.gltf", b"\xff\xfe not json"), ("list.gltf", b"[1, 2]"),
    ("fields.gltf", b'{"buffers": {"uri": 3}, "images": [null, {"uri": ["x"]}, {"uri": "data:,x"}]}'),
    ("odd.obj", b"mtllib\nmtllib \x00\xff\nmtllib .\nmtllib ../" + b"x" * 5000 + b"\n"),
])
def test_odd_references_never_raise(tmp_path, cache, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    assert len(entry_key(path, 30.0)) == 64
    with pytest.raises(MeshFileError):
        load_mesh_file(path)
    assert entries(cache) == []  # a failed load stores nothing


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "wrong shapes", "missing arrays",
                                    "other version", "pickled"])
def test_a_broken_entry_is_rebuilt_and_replaced(tmp_path, cache, damage):
    stl = write_stl(tmp_path / "m.stl")
    build = Counting(stl)
    want = cached_meshes(stl, CREASE_DEGREES, build)
    [entry] = entries(cache)
    data = entry.read_bytes()
    n = len(want[0].positions)
    good = dict(version=np.array(mesh_cache.FORMAT_VERSION), count=np.array(1), m0_positions=np.zeros((n, 3)),
                m0_normals=np.zeros((n, 3)), m0_uvs=np.zeros((n, 2)), m0_faces=np.zeros((4, 3), np.int64),
                m0_name=np.array("x"))
    if damage == "truncated":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        entry.write_bytes(rng(3).bytes(len(data)))
    elif damage == "empty":
        entry.write_bytes(b"")
    else:
        bad = {"wrong shapes": dict(good, m0_uvs=np.zeros((n, 3))),
               "missing arrays": {k: v for k, v in good.items() if k != "m0_normals"},
               "other version": dict(good, version=np.array(mesh_cache.FORMAT_VERSION + 1)),
               "pickled": dict(good, m0_name=np.array(["x"], dtype=object)),
               "bad map coordinates": dict(good, m0_map_uvs=np.array('{"texEmissive": [1, 0]}'))}[damage]
        with open(entry, "wb") as fh:
            np.savez(fh, **bad)
    assert_same(cached_meshes(stl, CREASE_DEGREES, build), want)
    assert build.calls == 2
    assert entries(cache) == [entry]
    assert_same(cached_meshes(stl, CREASE_DEGREES, refuse), want)


@pytest.mark.parametrize("where", ["file", "below a file"])
def test_an_unusable_cache_folder_still_loads(tmp_path, monkeypatch, capfd, where):
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    monkeypatch.setenv("MRE_CACHE_DIR", str(blocker if where == "file" else blocker / "meshes"))
    stl = write_stl(tmp_path / "m.stl")
    build = Counting(stl)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = [cached_meshes(stl, CREASE_DEGREES, build) for _ in range(2)]
        assert_same(load_mesh_file(stl), got[0])
    assert build.calls == 2
    assert blocker.read_text() == "not a folder"
    assert capfd.readouterr() == ("", "")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_cache_folder_still_loads(tmp_path, monkeypatch):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    monkeypatch.setenv("MRE_CACHE_DIR", str(folder))
    stl = write_stl(tmp_path / "m.stl")
    try:
        assert_same(load_mesh_file(stl), fresh(stl))
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("value", ["off", "OFF", "0", "none", "None", ""])
def test_the_cache_can_be_turned_off(tmp_path, monkeypatch, value):
    home, xdg = tmp_path / "home", tmp_path / "xdg"
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_CACHE_HOME", str(xdg))
    monkeypatch.setenv("MRE_CACHE_DIR", value)
    assert cache_dir() is None
    stl = write_stl(tmp_path / "m.stl")
    build = Counting(stl)
    cached_meshes(stl, CREASE_DEGREES, build)
    cached_meshes(stl, CREASE_DEGREES, build)
    load_mesh_file(stl)
    assert build.calls == 2
    assert not home.exists() and not xdg.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.stl"]


def test_where_the_cache_lives(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("MRE_CACHE_DIR")
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert cache_dir() == tmp_path / "home" / ".cache" / "mre" / "meshes"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "mre" / "meshes"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative")  # ignored, as the XDG spec says
    assert cache_dir() == tmp_path / "home" / ".cache" / "mre" / "meshes"
    monkeypatch.setenv("MRE_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_dir() == tmp_path / "mine"


def test_the_least_recently_used_entries_go_over_the_bound(tmp_path, cache, monkeypatch):
    stl = write_stl(tmp_path / "m.stl")
    load_mesh_file(stl, 10.0)
    size = entries(cache)[0].stat().st_size
    load_mesh_file(stl, 20.0)
    path = {c: cache / f"{entry_key(stl, c)}.npz" for c in (10.0, 20.0, 40.0)}
    os.utime(path[10.0], (1_000_000, 1_000_000))
    os.utime(path[20.0], (2_000_000, 2_000_000))
    monkeypatch.setenv("MRE_CACHE_MAX_BYTES", str(int(2.5 * size)))
    cached_meshes(stl, 10.0, refuse)  # a hit: 10° is now the most recently used
    load_mesh_file(stl, 40.0)  # three entries are over the bound: the oldest goes
    assert entries(cache) == sorted([path[10.0], path[40.0]])
    monkeypatch.setenv("MRE_CACHE_MAX_BYTES", "0")
    load_mesh_file(stl, 20.0)
    assert entries(cache) == []


def test_two_processes_storing_the_same_entry(tmp_path, cache):
    stl = write_stl(tmp_path / "m.stl")
    go = tmp_path / "go"
    script = textwrap.dedent(f"""
        import time
        from pathlib import Path
        import numpy as np
        from mre_graph.render.geometry import MeshData
        from mre_graph.render.mesh_cache import cached_meshes

        def build():
            print("built", flush=True)
            time.sleep(1.0)  # both processes are building when the first stores
            r = np.random.default_rng(7)
            n = 300_000
            return [MeshData(r.random((n, 3)), r.random((n, 3)), r.random((n, 2)),
                             r.integers(0, n, (n, 3)), "big", (0.1, 0.2, 0.3, 1.0))]

        while not Path({str(go)!r}).exists():
            time.sleep(0.001)
        [mesh] = cached_meshes(Path({str(stl)!r}), 30.0, build)
        print(len(mesh.positions), mesh.name)
        """)
    procs = [subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=dict(os.environ)) for _ in range(2)]
    go.touch()
    results = [p.communicate(timeout=120) + (p.returncode,) for p in procs]
    for out, err, code in results:
        assert code == 0 and err == "", err
        assert out.split("\n")[-2] == "300000 big"
    assert all(out.startswith("built") for out, _, _ in results)  # both missed and both stored
    [entry] = entries(cache)
    assert sorted(p.name for p in cache.iterdir()) == [entry.name]  # no temporary files left
    [mesh] = cached_meshes(stl, 30.0, refuse)
    assert len(mesh.positions) == 300_000 and mesh.color == (0.1, 0.2, 0.3, 1.0)


def test_bad_files_keep_their_errors(tmp_path, cache):
    with pytest.raises(MeshFileError, match="file not found"):
        load_mesh_file(tmp_path / "nothing.glb")
    stl = tmp_path / "liar.stl"
    stl.write_bytes(b"\0" * 80 + (10**6).to_bytes(4, "little") + b"\0" * 50)
    with pytest.raises(MeshFileError, match="claims"):
        load_mesh_file(stl)
    assert not cache.exists()


@pytest.mark.parametrize("module", ["geometry", "gltf", "mesh_files"])
def test_a_change_to_a_loaders_source_changes_every_key(tmp_path, monkeypatch, module):
    """Entries are prepared by the trimesh path, the glTF reader and what turns its primitives
    into meshes: an edit to any of their sources (a new engine version) is a new key, so no
    entry prepared by other code is read."""
    from mre_graph.render import geometry

    path = write_stl(tmp_path / "m.stl")
    before = entry_key(path, CREASE_DEGREES)
    copies = tmp_path / "render"
    copies.mkdir()
    for source in mesh_cache.LOADERS:  # the loaders' folder, copied, one of them edited
        text = Path(geometry.__file__).with_name(source).read_bytes()
        (copies / source).write_bytes(text + (b"\n# edited\n" if source == f"{module}.py" else b""))
    monkeypatch.setattr(geometry, "__file__", str(copies / "geometry.py"))
    mesh_cache._code_version.cache_clear()
    try:
        assert entry_key(path, CREASE_DEGREES) != before
    finally:
        monkeypatch.undo()
        mesh_cache._code_version.cache_clear()
    assert entry_key(path, CREASE_DEGREES) == before
