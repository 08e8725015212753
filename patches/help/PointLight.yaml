# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  PointLight: a light at a point, attenuated by 1 / (a0 + a1 d + a2 d^2), with the
  PhongPoint_MRT shader.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [12, 0, 12], color: [0.5, 0.5, 0.48]}
      - {primitive: sphere, radius: 0.7, segments: 48, translate: [-0.7, 0.7, 0], color: [0.85, 0.45, 0.3], power: 40}
      - {primitive: box, size: [0.9, 0.9, 0.9], translate: [0.9, 0.45, -0.5], rotate: [0, 30, 0], color: [0.3, 0.45, 0.85]}
  camera: {type: Camera, position: [2.5, 2.2, 4], target: [0, 0.5, 0], fov: 45}
  sun: {type: PointLight, position: [0.2, 1.8, 1.2], intensity: 4, attenuation: [1, 0, 0.5]}
  front: {type: FillFront, shader: PhongPoint_MRT, background: [0.3, 0.4, 0.55]}  # a blue-grey sky where nothing is drawn (black would hide the silhouettes)
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  image: front.color
