# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  ToneMap: a sphere and a box under a sun three times brighter than white, mapped
  to the display by Hable's filmic curve (highlights roll off instead of clipping),
  with a vignette. Try curve: reinhard, aces, neutral or none; ev; hue_shift;
  saturation; levels_gamma; vignette_amount. Output hdr is the linear input.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [12, 0, 12], color: [0.3, 0.3, 0.3]}
      - {primitive: sphere, radius: 0.7, segments: 48, translate: [-0.6, 0.7, 0], color: [0.9, 0.5, 0.3],
         specular: [1, 1, 1], power: 40}
      - {primitive: box, size: [0.9, 0.9, 0.9], translate: [1.0, 0.45, -0.4], rotate: [0, 30, 0], color: [0.3, 0.5, 0.9]}
  camera: {type: Camera, position: [2.5, 2.2, 4], target: [0, 0.5, 0], fov: 45}
  sun: {type: DirectionalLight, direction: [-0.5, -1, -0.4], intensity: 3.0, ambient: [0.2, 0.22, 0.26]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.5, 0.7, 1.1]}
  tone: {type: ToneMap, curve: hable, vignette_amount: 0.5}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> tone.input
outputs:
  image: tone.output
  hdr: front.color
