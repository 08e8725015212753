"""The render toolkit nodes share (not the engine core), part of the public node API: scene
values and transforms, geometry and mesh files, image files, environment maps, drawing scenes,
shadow spaces, the compute raster. Nodes import it as ``from mre_graph.render import ...``;
the modules behind it may change.
"""
from ..imageio import ImageError, linear_to_srgb, read_image, srgb_to_linear
from ..materials import MaterialShader, load_texture_file
from .drawing import (batching, draw_scene, front_uniforms, instance_buffer, material_textures, material_uniforms,
                      relative_view)
from .environment import Environment, face_directions, sample_equirect
from .geometry import CREASE_DEGREES, PRIMITIVES, DegeneratePrimitive, MeshData, MeshFileError, primitive
from .gltf import read_gltf_camera
from .gltf_info import GLTF_SUFFIXES, inspect_gltf
from .mesh_files import load_mesh_file
from .raster import raster_mode, rasterise_back, rasterise_scene
from .scene import Camera, GPUMesh, Light, Material, Scene, SceneObject
from .shadows import CUBE_COLUMNS, cube_face_rotation, fit_cube, fit_directional, fit_point, frustum_holds
from .transforms import look_at, normal_matrices, repeat_to, rotations_euler, trs_many
from .visbuffer import Material as VisibilityMaterial

__all__ = [
    "CREASE_DEGREES", "CUBE_COLUMNS", "Camera", "DegeneratePrimitive", "Environment", "GLTF_SUFFIXES", "GPUMesh",
    "ImageError", "Light", "Material", "MeshData", "MeshFileError", "PRIMITIVES", "Scene", "SceneObject",
    "VisibilityMaterial", "batching", "cube_face_rotation", "draw_scene", "face_directions", "fit_cube",
    "fit_directional", "fit_point", "front_uniforms", "frustum_holds", "inspect_gltf", "instance_buffer", "linear_to_srgb",
    "MaterialShader", "load_mesh_file", "load_texture_file", "look_at", "material_textures", "material_uniforms", "normal_matrices", "primitive", "raster_mode",
    "rasterise_back", "rasterise_scene", "read_gltf_camera", "read_image", "relative_view", "repeat_to", "rotations_euler", "sample_equirect", "srgb_to_linear",
    "trs_many",
]
