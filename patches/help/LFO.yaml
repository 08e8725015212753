# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  LFO: an oscillator in [0, 1]; here it moves a sphere (render --frames 30).
settings: {size: [320, 180], frames: 30}
nodes:
  wave: {type: LFO, period: 1, shape: sine}
  x: {type: Math, b: 2, op: multiply}
  v: {type: Vector, y: 0.6}
  ball: {type: Mesh, primitive: sphere, radius: 0.6}
  camera: {type: Camera, position: [1, 1, 5], target: [1, 0.5, 0]}
  sun: {type: DirectionalLight}
  front: {type: FillFront}
links:
  - wave.output -> x.a
  - x.output -> v.x
  - v.xyz -> ball.translate
  - ball.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  image: front.color
