# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Fog: exponential distance fog from FillFront's colour and position buffers.
  A row of columns recedes into exp_sun fog; the camera looks towards the sun,
  whose glow tints the fog (try technique exp or exp_height, or density 0).
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [200, 0, 200], color: [0.5, 0.5, 0.45]}
      - {primitive: cylinder, radius: 0.3, height: 3, translate: [[-2, 1.5, 0], [-2, 1.5, -6], [-2, 1.5, -12], [-2, 1.5, -18], [2, 1.5, -3], [2, 1.5, -9], [2, 1.5, -15], [2, 1.5, -21]], color: [0.7, 0.3, 0.2]}
  camera: {type: Camera, position: [0, 1.6, 6], target: [0, 1.5, -10], fov: 50}
  sun: {type: DirectionalLight, direction: [0.2, -0.25, 1], intensity: 1.2, ambient: [0.15, 0.15, 0.17]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.1, 0.15, 0.3]}
  fog: {type: Fog, technique: exp_sun, density: 0.05, fog_color: [0.2, 0.24, 0.32], sun_power: 8, sun_strength: 0.6}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> fog.color
  - front.position -> fog.position
  - camera.camera -> fog.camera
  - sun.light -> fog.sun
outputs:
  image: fog.output
