mre: 1
description: >
  The default patch: the demo scene through the front pass. Later passes of the
  engine (shadows, SSAO, fog, DoF, glare, tone mapping, FXAA) build on this.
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
  image: front.color
  position: front.position
  normal: front.normal
