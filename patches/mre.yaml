# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The default patch: the demo scene through the engine built so far. The front
  pass (MRT) with variance shadow maps from the sun, then SSAO and cube-map
  illumination from a procedural sky. Fog, depth of field, glare, tone mapping and
  FXAA follow as the engine grows.
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.4, ambient: [0, 0, 0]}
  shadow: {type: VSMShadow, size: 1024, radius: 2}
  front: {type: FillFront, shader: PhongDirectional_MRT_VSM, background: [0.3, 0.4, 0.6]}
  sky: {type: Cubemap, source: sky, size: 64, sun_direction: [-0.45, -1, -0.35], intensity: 0.35}
  gi: {type: SSAOCubemap, radius: 0.6, diffuse: [0.5, 0.5, 0.5]}
links:
  - scene.scene -> shadow.scene
  - sun.light -> shadow.light
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - shadow.shadow -> front.shadow
  - front.color -> gi.color
  - front.position -> gi.position
  - front.normal -> gi.normal
  - camera.camera -> gi.camera
  - sky.cubemap -> gi.cubemap
outputs:
  image: gi.color
  front: front.color
  position: front.position
  normal: front.normal
  ao: gi.ao
