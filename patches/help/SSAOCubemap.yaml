# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  SSAOCubemap (module): SSAO then cube-map illumination, the seed's "SSAO and Cubemap
  Illumination" module.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [12, 0, 12], color: [0.5, 0.5, 0.48]}
      - {primitive: sphere, radius: 0.7, segments: 48, translate: [-0.7, 0.7, 0], color: [0.85, 0.45, 0.3], power: 40}
      - {primitive: box, size: [0.9, 0.9, 0.9], translate: [0.9, 0.45, -0.5], rotate: [0, 30, 0], color: [0.3, 0.45, 0.85]}
  camera: {type: Camera, position: [2.5, 2.2, 4], target: [0, 0.5, 0], fov: 45}
  sun: {type: DirectionalLight, direction: [-0.5, -1, -0.4], intensity: 1.0, ambient: [0, 0, 0]}
  front: {type: FillFront, background: [0.3, 0.4, 0.6]}
  sky: {type: Cubemap, size: 32, intensity: 0.8}
  gi: {type: SSAOCubemap, radius: 0.6, diffuse: [0.6, 0.6, 0.6]}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> gi.color
  - front.position -> gi.position
  - front.normal -> gi.normal
  - camera.camera -> gi.camera
  - sky.cubemap -> gi.cubemap
outputs:
  image: gi.color
  ao: gi.ao
