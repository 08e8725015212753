# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Cubemap: a procedural sky (or an equirect image, or six faces) as a cube map, seen
  here as the mirror reflection in a sphere.
settings: {size: [320, 180]}
nodes:
  ball: {type: Mesh, primitive: sphere, radius: 1, segments: 64, color: [0, 0, 0], specular: [0, 0, 0]}
  camera: {type: Camera, position: [0, 0.3, 3], target: [0, 0, 0], fov: 40}
  sun: {type: DirectionalLight, intensity: 0, ambient: [0, 0, 0]}
  front: {type: FillFront, shader: Constant_MRT, background: [0.18, 0.18, 0.2]}  # grey around the sphere
  sky: {type: Cubemap, size: 64, sun_intensity: 20}
  light: {type: CubemapIllumination, diffuse: [0, 0, 0], specular: 1.0}
links:
  - ball.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> light.color
  - front.position -> light.position
  - front.normal -> light.normal
  - sky.cubemap -> light.cubemap
  - camera.camera -> light.camera
outputs:
  image: light.output
