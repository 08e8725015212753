# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The demo scene with SSAO and cube-map illumination (the SSAOCubemap module):
  the sun lights the scene directly, a procedural sky cube map adds the ambient
  light, occluded by SSAO.
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.0, ambient: [0, 0, 0]}
  sky: {type: Cubemap, source: sky, size: 64, sun_direction: [-0.45, -1, -0.35], intensity: 0.8}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.3, 0.4, 0.6]}
  gi: {type: SSAOCubemap, radius: 0.6, diffuse: [0.6, 0.6, 0.6]}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> gi.color
  - front.position -> gi.position
  - front.normal -> gi.normal
  - front.back -> gi.back
  - camera.camera -> gi.camera
  - sky.cubemap -> gi.cubemap
outputs:
  image: gi.color
  ao: gi.ao
