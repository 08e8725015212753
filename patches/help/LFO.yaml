# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  LFO: an oscillator in [0, 1]; here it moves a sphere from x = 0 to x = 2 once a
  second. Frame 0 shows it at x = 0; render a sequence to see it move:
  mre render LFO.yaml -o l.png --frames 30.
settings: {size: [320, 180]}
nodes:
  wave: {type: LFO, period: 1, shape: sine}
  x: {type: Math, b: 2, op: multiply}
  v: {type: Vector, y: 0.6}
  ball: {type: Mesh, primitive: sphere, radius: 0.6}
  camera: {type: Camera, position: [1, 1, 5], target: [1, 0.5, 0]}
  sun: {type: DirectionalLight, intensity: 1.2, ambient: [0.15, 0.15, 0.18]}  # the default (3) would saturate the sphere
  front: {type: FillFront, background: [0.3, 0.4, 0.55]}  # a blue-grey sky where nothing is drawn (black would hide the silhouettes)
links:
  - wave.output -> x.a
  - x.output -> v.x
  - v.xyz -> ball.translate
  - ball.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  image: front.color
