# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  DemoScene (module): the built-in demo scene: ground, walls with steps, boxes,
  spheres, a torus and a column.
settings: {size: [320, 180]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1, ambient: [0.12, 0.12, 0.14]}
  front: {type: FillFront, background: [0.3, 0.4, 0.6]}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  image: front.color
