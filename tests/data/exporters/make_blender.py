"""Writes the Blender-exported glTF files of this folder (not run by the tests: CI has no Blender).

    blender -b --factory-startup -P tests/data/exporters/make_blender.py

Each scene is built from nothing (the startup objects deleted), one feature a file, and exported
with Blender's own glTF exporter (glTF-Blender-IO, shipped with Blender). Blender is Z-up and the
exporter turns it Y-up: Blender (x, y, z) is glTF (x, z, -y). So every quad here is built in
Blender's XZ plane facing -Y, which is glTF's XY plane facing +Z, where the tests' camera looks
from +Z. Quads span -1..1 unless said otherwise; their uvs put the image upright (Blender's uv
origin is the image's bottom-left). The values the tests expect are the constants below
(tests/test_gltf_exporters.py holds the same numbers).
"""
import math
import os
import tempfile

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
SCRATCH = tempfile.mkdtemp()  # the PNGs before export (the exporter copies or embeds them)

# an 8x8 texture of four 4x4 quadrants of 8-bit sRGB texels (alpha 255), by quadrant of the image
QUADRANTS = {"bottom_left": (200, 100, 50), "bottom_right": (50, 200, 100),
             "top_left": (100, 50, 200), "top_right": (128, 128, 128)}
BASE_FACTOR = (0.5, 1.0, 0.75, 1.0)  # linear, multiplies the texture
def VERTEX_COLOUR(x, y):  # linear, at glTF's (x, y) of a corner of the quad
    return (0.5 + 0.4 * x, 0.45 + 0.35 * y, 0.3 - 0.1 * x + 0.15 * y)
METALLIC, ROUGHNESS, METAL_BASE = 0.8, 0.3, (0.9, 0.6, 0.2)
# metallic-roughness map: left half (G rough 255, B metal 0), right half (G 128, B 255), linear bytes
MR_LEFT, MR_RIGHT = (0, 255, 0), (0, 128, 255)
EMISSION, EMISSION_STRENGTH = (1.0, 0.5, 0.25), 4.0
NORMAL_TEXEL = (0.3, 0.5, 0.8)  # tangent-space normal before normalising, stored as 8-bit
ALPHA_CUTOFF = 0.5


def clear():
    for collection in (bpy.data.objects, bpy.data.meshes, bpy.data.materials, bpy.data.images):
        for item in list(collection):
            collection.remove(item)


def png(name, width, height, texel, non_color=False):
    """An image of texel(x, y) -> (r, g, b, a) bytes, x right, y up from the bottom row, saved as
    PNG and loaded back (so the exporter takes the file as it is)."""
    image = bpy.data.images.new(name, width, height, alpha=True)
    pixels = []
    for y in range(height):
        for x in range(width):
            pixels += [c / 255.0 for c in texel(x, y)]
    image.pixels = pixels
    path = os.path.join(SCRATCH, name + ".png")
    image.filepath_raw = path
    image.file_format = "PNG"
    image.save()
    bpy.data.images.remove(image)
    loaded = bpy.data.images.load(path)
    if non_color:
        loaded.colorspace_settings.name = "Non-Color"
    return loaded


def quadrant_texel(x, y, alpha=None):
    side = ("top_" if y >= 4 else "bottom_") + ("right" if x >= 4 else "left")
    a = 255 if alpha is None else alpha(x, y)
    return QUADRANTS[side] + (a,)


def quad(name, half=(1.0, 1.0), material=None):
    """A quad in glTF's XY plane facing +Z (Blender's XZ plane facing -Y), upright uvs."""
    hx, hy = half
    verts = [(-hx, 0.0, -hy), (hx, 0.0, -hy), (hx, 0.0, hy), (-hx, 0.0, hy)]
    polys = [(0, 1, 2, 3)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], polys)
    uv = mesh.uv_layers.new(name="UVMap")
    for loop in mesh.loops:
        x, _, z = verts[loop.vertex_index]
        uv.data[loop.index].uv = (x / (2 * hx) + 0.5, z / (2 * hy) + 0.5)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    if material is not None:
        mesh.materials.append(material)
    return obj


def principled(name):
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    material.use_backface_culling = True  # one-sided unless a scene says otherwise (doubleSided false)
    bsdf = material.node_tree.nodes["Principled BSDF"]
    return material, material.node_tree, bsdf


def image_node(tree, image, mapping=None):
    node = tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    node.interpolation = "Linear"
    if mapping is not None:
        tree.links.new(mapping.outputs["Vector"], node.inputs["Vector"])
    return node


def export(name, fmt="GLB", **options):
    path = os.path.join(HERE, name + (".glb" if fmt == "GLB" else ".gltf"))
    bpy.ops.export_scene.gltf(filepath=path, export_format=fmt, export_cameras=False, export_lights=False,
                              export_extras=False, export_animations=False, **options)
    print("wrote", path)


def textured():
    """Base-colour texture times a base colour factor (a Mix multiply node), as .gltf + .bin + PNG."""
    clear()
    material, tree, bsdf = principled("textured")
    texture = image_node(tree, png("quadrants", 8, 8, quadrant_texel))
    mix = tree.nodes.new("ShaderNodeMix")  # the exporter reads a colour multiply's constant as the factor
    mix.data_type, mix.blend_type = "RGBA", "MULTIPLY"
    mix.inputs[0].default_value = 1.0
    mix.inputs[7].default_value = BASE_FACTOR
    tree.links.new(texture.outputs["Color"], mix.inputs[6])
    tree.links.new(mix.outputs[2], bsdf.inputs["Base Color"])
    bsdf.inputs["Metallic"].default_value = 0.0
    quad("textured", material=material)
    export("blender_textured", fmt="GLTF_SEPARATE")


def vertex_colours():
    """A quad whose four vertices carry linear colours (a float colour attribute on points, read
    into the base colour by a Color Attribute node): VERTEX_COLOUR(x, y) at its corners, an affine
    function, so that any triangulation interpolates it to the same value everywhere. (Colours on
    face corners are written wrongly by this exporter version: by vertex index, unsplit.)"""
    clear()
    material, tree, bsdf = principled("vertex colours")
    attribute = tree.nodes.new("ShaderNodeVertexColor")
    attribute.layer_name = "Col"
    tree.links.new(attribute.outputs["Color"], bsdf.inputs["Base Color"])
    obj = quad("vertex_colours", material=material)
    colours = obj.data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    for vertex in obj.data.vertices:
        x, y = vertex.co.x, vertex.co.z  # glTF's x and y
        colours.data[vertex.index].color = VERTEX_COLOUR(x, y) + (1.0,)
    obj.data.color_attributes.render_color_index = obj.data.color_attributes.find("Col")
    export("blender_vertex_colours")


def metal_rough():
    """Two quads: factors only (left, at x = -1.1), and a metallic-roughness map (right, x = 1.1)
    read through Separate Color (G roughness, B metallic)."""
    clear()
    plain, tree, bsdf = principled("factors")
    bsdf.inputs["Base Color"].default_value = METAL_BASE + (1.0,)
    bsdf.inputs["Metallic"].default_value = METALLIC
    bsdf.inputs["Roughness"].default_value = ROUGHNESS
    mapped, tree, bsdf = principled("map")
    bsdf.inputs["Base Color"].default_value = METAL_BASE + (1.0,)
    image = png("metal_rough", 8, 8, lambda x, y: (MR_RIGHT if x >= 4 else MR_LEFT) + (255,), non_color=True)
    # the exporter follows Separate Color (not the legacy Separate RGB, whose channels it reads as R)
    separate = tree.nodes.new("ShaderNodeSeparateColor")
    tree.links.new(image_node(tree, image).outputs["Color"], separate.inputs["Color"])
    tree.links.new(separate.outputs["Green"], bsdf.inputs["Roughness"])
    tree.links.new(separate.outputs["Blue"], bsdf.inputs["Metallic"])
    left = quad("factors", material=plain)
    left.location = (-1.1, 0, 0)
    right = quad("map", material=mapped)
    right.location = (1.1, 0, 0)
    export("blender_metal_rough")


def alpha_and_sides():
    """Alpha clip: the quadrant texture with alpha 0 in its top-left quadrant (cut out), at x = -1.1;
    beside it (x = 1.1) two quads facing away from +Z, the upper with backface culling off
    (double-sided), the lower with it on."""
    clear()
    clip, tree, bsdf = principled("clip")
    clip.blend_method = "CLIP"
    clip.alpha_threshold = ALPHA_CUTOFF
    image = png("cut", 8, 8, lambda x, y: quadrant_texel(x, y, lambda x, y: 0 if x < 4 and y >= 4 else 255))
    texture = image_node(tree, image)
    tree.links.new(texture.outputs["Color"], bsdf.inputs["Base Color"])
    tree.links.new(texture.outputs["Alpha"], bsdf.inputs["Alpha"])
    both, tree, bsdf = principled("double sided")
    both.use_backface_culling = False
    bsdf.inputs["Base Color"].default_value = (0.2, 0.7, 0.3, 1.0)
    one, tree, bsdf = principled("one sided")
    bsdf.inputs["Base Color"].default_value = (0.7, 0.2, 0.3, 1.0)
    left = quad("clip", material=clip)
    left.location = (-1.1, 0, 0)
    for name, material, z in (("double_sided", both, 0.55), ("one_sided", one, -0.55)):
        obj = quad(name, half=(1.0, 0.5), material=material)
        obj.location = (1.1, 0, z)
        obj.rotation_euler = (0, 0, math.pi)  # turned about glTF's y: facing -Z, away from the camera
    export("blender_alpha_sides")


def emissive():
    """Black base colour, emission colour EMISSION at strength 4 (KHR_materials_emissive_strength)."""
    clear()
    material, tree, bsdf = principled("glow")
    bsdf.inputs["Base Color"].default_value = (0, 0, 0, 1)
    bsdf.inputs["Metallic"].default_value = 0.0
    bsdf.inputs["Emission"].default_value = EMISSION + (1.0,)
    bsdf.inputs["Emission Strength"].default_value = EMISSION_STRENGTH
    quad("glow", material=material)
    export("blender_emissive")


def normal_map():
    """One tangent-space normal over the whole map (Normal Map node, strength 1), tangents exported."""
    clear()
    material, tree, bsdf = principled("bumped")
    stored = tuple(round((c / math.sqrt(sum(v * v for v in NORMAL_TEXEL)) * 0.5 + 0.5) * 255) for c in NORMAL_TEXEL)
    image = png("normal", 4, 4, lambda x, y: stored + (255,), non_color=True)
    normal = tree.nodes.new("ShaderNodeNormalMap")
    normal.inputs["Strength"].default_value = 1.0
    tree.links.new(image_node(tree, image).outputs["Color"], normal.inputs["Color"])
    tree.links.new(normal.outputs["Normal"], bsdf.inputs["Normal"])
    quad("bumped", material=material)
    export("blender_normal_map", export_tangents=True)


def hierarchy():
    """A parent quad (0.25 x 0.25 half-size) at glTF (0.5, 0, 0), turned 90 degrees about glTF +Z
    and scaled 2; its child, a 0.25 x 0.125 quad, at (0.5, 0, 0) in the parent's frame: world
    centre (0.5, 1, 0), half-extents 0.25 across and 0.5 up."""
    clear()
    red, _, bsdf = principled("parent")
    bsdf.inputs["Base Color"].default_value = (1, 0, 0, 1)
    blue, _, bsdf = principled("child")
    bsdf.inputs["Base Color"].default_value = (0, 0, 1, 1)
    parent = quad("parent", half=(0.25, 0.25), material=red)
    parent.location = (0.5, 0, 0)
    parent.rotation_euler = (0, -math.pi / 2, 0)  # about Blender -Y, which is glTF +Z
    parent.scale = (2, 2, 2)
    child = quad("child", half=(0.25, 0.125), material=blue)
    child.parent = parent
    child.location = (0.5, 0, 0)
    export("blender_hierarchy")


def texture_transform():
    """The quadrant texture through a Mapping node (point: rotation 90 degrees, location (1, 0)),
    which the exporter writes as KHR_texture_transform: Blender's uv' = R(90) uv + (1, 0) =
    (1 - v, u), so the quad's bottom-left shows the image's bottom-right, and so on round."""
    clear()
    material, tree, bsdf = principled("mapped")
    coords = tree.nodes.new("ShaderNodeTexCoord")
    mapping = tree.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "POINT"
    mapping.inputs["Location"].default_value = (1.0, 0.0, 0.0)
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.pi / 2)
    tree.links.new(coords.outputs["UV"], mapping.inputs["Vector"])
    texture = image_node(tree, png("quadrants", 8, 8, quadrant_texel), mapping)
    tree.links.new(texture.outputs["Color"], bsdf.inputs["Base Color"])
    quad("mapped", material=material)
    export("blender_texture_transform")


def second_uv_set():
    """A quad with two uv maps: UVMap upright, read by the base colour (the quadrant texture), and
    UVMap.001 turned 90 degrees (Blender's (u1, v1) = (v, 1 - u) of the upright ones), read by the
    emission (the same image) through a Mapping node (point: location (0.5, 0)); the exporter
    writes the emissive texture with texCoord 1 and a KHR_texture_transform of its own."""
    clear()
    material, tree, bsdf = principled("two sets")
    image = png("quadrants", 8, 8, quadrant_texel)
    tree.links.new(image_node(tree, image).outputs["Color"], bsdf.inputs["Base Color"])
    second = tree.nodes.new("ShaderNodeUVMap")
    second.uv_map = "UVMap.001"
    mapping = tree.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "POINT"
    mapping.inputs["Location"].default_value = (0.5, 0.0, 0.0)
    tree.links.new(second.outputs["UV"], mapping.inputs["Vector"])
    tree.links.new(image_node(tree, image, mapping).outputs["Color"], bsdf.inputs["Emission"])
    bsdf.inputs["Emission Strength"].default_value = 1.0
    bsdf.inputs["Metallic"].default_value = 0.0
    obj = quad("two_sets", material=material)
    turned = obj.data.uv_layers.new(name="UVMap.001")
    upright = obj.data.uv_layers["UVMap"]
    for loop in obj.data.loops:
        u, v = upright.data[loop.index].uv
        turned.data[loop.index].uv = (v, 1.0 - u)
    obj.data.uv_layers.active = upright
    export("blender_second_uv")


for scene in (textured, vertex_colours, metal_rough, alpha_and_sides, emissive, normal_map, hierarchy,
              texture_transform, second_uv_set):
    scene()
