# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Vector: joins numbers into vectors; x, y and z place a sphere.
settings: {size: [320, 180]}
nodes:
  v: {type: Vector, x: 0.5, y: 0.6, z: 0}
  ball: {type: Mesh, primitive: sphere, radius: 0.6, color: [0.2, 0.6, 0.3]}
  camera: {type: Camera, position: [0, 1, 4], target: [0, 0.5, 0]}
  sun: {type: DirectionalLight, intensity: 1.2, ambient: [0.15, 0.15, 0.18]}  # the default (3) would saturate the sphere
  front: {type: FillFront, background: [0.3, 0.4, 0.55]}  # a blue-grey sky where nothing is drawn (black would hide the silhouettes)
links:
  - v.xyz -> ball.translate
  - ball.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  image: front.color
