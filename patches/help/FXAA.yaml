# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  FXAA: flat-coloured objects (hard, aliased edges) through ToneMap, which puts
  luma in alpha, then FXAA. Compare image with aliased; try preset: low|medium|
  high|ultra, edge_threshold, subpix: 0 (no sub-pixel blend: 45-degree edges stay
  stepped) or 1.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [12, 0, 12], color: [0.2, 0.22, 0.25]}
      - {primitive: sphere, radius: 0.7, segments: 48, translate: [-0.6, 0.7, 0], color: [0.9, 0.5, 0.3]}
      - {primitive: box, size: [0.9, 0.9, 0.9], translate: [1.0, 0.45, -0.4], rotate: [0, 30, 0], color: [0.3, 0.5, 0.9]}
      - {primitive: box, size: [0.05, 2.0, 0.05], translate: [0.2, 1.0, -1.0], rotate: [0, 0, 12], color: [1, 1, 1]}
  camera: {type: Camera, position: [2.5, 2.2, 4], target: [0, 0.5, 0], fov: 45}
  front: {type: FillFront, shader: Constant_MRT, background: [0.6, 0.75, 0.95]}
  tone: {type: ToneMap, curve: none, auto_exposure: false}
  aa: {type: FXAA}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - front.color -> tone.input
  - tone.output -> aa.input
outputs:
  image: aa.output
  aliased: tone.output
