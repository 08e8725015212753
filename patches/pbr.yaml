# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  A glTF model drawn as authored: material_study.glb (written by trimesh's exporter, see
  examples/material_study.py) holds metallic-roughness materials. FillFront's Phong shader
  gives way to its PBR counterpart (PBRDirectional_MRT_VSM) for them: gold and plastic spheres
  sweep roughness, the floor's metallic-roughness map alternates polished and matte tiles, the
  glowing sphere's emissive light blooms through Glare, and the panel's alpha-masked holes are
  cut out of it and of its shadow. The sky lights them as image-based light (FillFront's
  environment): diffuse from its irradiance, reflections blurred by roughness, kept apart in
  FillFront's ambient for the SSAO to occlude. VSM shadows, SSAO with cube-map light, glare,
  tone mapping and FXAA as in mre.yaml.
settings: {size: [640, 360], fps: 30}
nodes:
  scene: {type: Scene, objects: [{file: material_study.glb}]}
  camera: {type: Camera, position: [0.6, 3.2, 6.4], target: [0.2, 0.4, -0.6], fov: 40}
  sun: {type: DirectionalLight, direction: [0.5, -0.7, 0.5], intensity: 2.6, color: [1.0, 0.93, 0.82],
        ambient: [0.3, 0.32, 0.36]}
  sky: {type: Cubemap, source: sky, size: 64, sun_direction: [0.5, -0.7, 0.5], intensity: 0.35}
  shadow: {type: VSMShadow, size: 1024, radius: 2}
  front: {type: FillFront, shader: PhongDirectional_MRT_VSM, background: [0.45, 0.6, 0.95]}
  gi: {type: SSAOCubemap, radius: 0.5, diffuse: [0.2, 0.2, 0.2], specular: 0.02}
  glare: {type: Glare, threshold: 0.8, intensity: 0.3, streaks: 4, streak_intensity: 0.15}
  tonemap: {type: ToneMapping, key: 0.35, saturation: 1.1, contrast: 1.05}
  fxaa: {type: FXAA, preset: high}
links:
  - scene.scene -> shadow.scene
  - sun.light -> shadow.light
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - shadow.shadow -> front.shadow
  - sky.cubemap -> front.environment
  - front.ambient -> gi.ambient
  - front.color -> gi.color
  - front.position -> gi.position
  - front.normal -> gi.normal
  - front.back -> gi.back
  - camera.camera -> gi.camera
  - sky.cubemap -> gi.cubemap
  - gi.color -> glare.input
  - glare.output -> tonemap.input
  - tonemap.output -> fxaa.input
outputs:
  image: fxaa.output
  color: front.color
  normal: front.normal
  ao: gi.ao
