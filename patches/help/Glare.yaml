# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Glare: three small lights on a dim checker floor bloom and streak; the red one is a
  firefly (6e4) that the clamp keeps in proportion.
settings: {size: [320, 180]}
nodes:
  floor: {type: Pattern, kind: checker, cells: 12, color_a: [0.02, 0.02, 0.02], color_b: [0.08, 0.08, 0.08]}
  lights:
    type: Scene
    objects:
      - {primitive: sphere, radius: 0.06, translate: [-0.6, 0.1, 0], shader: Constant_MRT, color: [30, 30, 30]}
      - {primitive: sphere, radius: 0.03, translate: [0.1, -0.15, 0], shader: Constant_MRT, color: [60000, 2000, 2000]}
      - {primitive: box, size: [0.2, 0.2, 0.2], translate: [0.7, 0.2, 0], rotate: [20, 30, 0], shader: Constant_MRT, color: [4, 6, 12]}
  camera: {type: Camera, position: [0, 0, 3], target: [0, 0, 0], fov: 40}
  front: {type: FillFront, shader: Constant_MRT, background: [0, 0, 0]}
  over: {type: Blend, mode: add, amount: 1}
  glare: {type: Glare, streaks: 6, streak_angle: 15}
links:
  - lights.scene -> front.scene
  - camera.camera -> front.camera
  - front.color -> over.a
  - floor.output -> over.b
  - over.output -> glare.input
outputs:
  image: glare.output
  glare: glare.glare
