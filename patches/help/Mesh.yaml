# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Mesh: one object (a primitive or a mesh file) with its transform and material; here a
  torus drawn three times by a spread of translations and rotations.
settings: {size: [320, 180]}
nodes:
  torus: {type: Mesh, primitive: torus, radius: 0.5, tube: 0.18, translate: [[-1.2, 0.5, 0], [0, 0.5, 0], [1.2, 0.5, 0]], rotate: [[90, 0, 0], [60, 30, 0], [30, 60, 0]], color: [0.9, 0.7, 0.2], specular: [0.9, 0.8, 0.5], power: 60}
  camera: {type: Camera, position: [0, 1.8, 4], target: [0, 0.5, 0], fov: 40}
  sun: {type: DirectionalLight, direction: [-0.5, -1, -0.4], intensity: 1.2, ambient: [0.15, 0.15, 0.18]}
  front: {type: FillFront, background: [0.1, 0.1, 0.12]}
links:
  - torus.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  image: front.color
