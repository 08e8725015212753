# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The demo scene through the front pass (MRT). Render each buffer with
  --output color|position|normal (use .exr for the float buffers).
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1, ambient: [0.12, 0.12, 0.14]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
outputs:
  color: front.color
  position: front.position
  normal: front.normal
