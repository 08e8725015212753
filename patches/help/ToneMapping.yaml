# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  ToneMapping (module): luminance, adaptation and the filmic tone map in one node, on a
  scene whose sun is three times brighter than white. Frame 0 is already exposed for
  the scene (the adaptation starts at its luminance); render a sequence
  (-o t.png --frames 10) to see the exposure hold, and try ev or vignette_amount.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [12, 0, 12], color: [0.5, 0.5, 0.48]}
      - {primitive: sphere, radius: 0.7, segments: 48, translate: [-0.7, 0.7, 0], color: [0.85, 0.45, 0.3], power: 40}
      - {primitive: box, size: [0.9, 0.9, 0.9], translate: [0.9, 0.45, -0.5], rotate: [0, 30, 0], color: [0.3, 0.45, 0.85]}
  camera: {type: Camera, position: [2.5, 2.2, 4], target: [0, 0.5, 0], fov: 45}
  sun: {type: DirectionalLight, direction: [-0.5, -1, -0.4], intensity: 3, ambient: [0.2, 0.2, 0.24]}
  front: {type: FillFront, background: [0.5, 0.7, 1.1]}
  tone: {type: ToneMapping, vignette_amount: 0.3}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> tone.input
outputs:
  image: tone.output
  luminance: tone.luminance
