# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Group: joins scenes into one (as vvvv's Group); two Mesh nodes drawn together.
settings: {size: [320, 180]}
nodes:
  ground: {type: Mesh, primitive: plane, size: [8, 0, 8], color: [0.5, 0.5, 0.5]}
  ball: {type: Mesh, primitive: sphere, radius: 0.6, translate: [0, 0.6, 0], color: [0.8, 0.2, 0.2]}
  both: {type: Group}
  camera: {type: Camera, position: [2.5, 2.2, 4], target: [0, 0.5, 0], fov: 45}
  sun: {type: DirectionalLight, intensity: 1.2, ambient: [0.15, 0.15, 0.18]}  # the default (3) would saturate the grey ground
  front: {type: FillFront, background: [0.3, 0.4, 0.55]}  # a blue-grey sky where nothing is drawn (black would hide the silhouettes)
links:
  - ground.scene -> both.input1
  - ball.scene -> both.input2
  - both.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  image: front.color
