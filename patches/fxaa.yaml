# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The demo scene through ToneMap and FXAA, the engine's last two passes: ToneMap
  writes display colour with luma in alpha, FXAA reads it and anti-aliases the
  edges. Compare the outputs image and aliased (--output all), or try
  --set aa.preset=low, aa.subpix=1.
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 2.5, ambient: [0.1, 0.1, 0.12]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.45, 0.6, 0.9]}
  tone: {type: ToneMap, curve: hable, ev: 0.0}
  aa: {type: FXAA, preset: high}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> tone.input
  - tone.output -> aa.input
outputs:
  image: aa.output
  aliased: tone.output
