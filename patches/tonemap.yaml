# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The demo scene under a bright sun (HDR highlights well above 1) through ToneMap:
  Hable's filmic curve, a little colour correction and a vignette, all in one pass.
  Try --set tone.curve=aces (or reinhard, neutral, none), tone.ev=1, tone.saturation=0.
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 2.5, ambient: [0.1, 0.1, 0.12]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.45, 0.6, 0.9]}
  tone:
    type: ToneMap
    curve: hable
    ev: 0.0
    saturation: 1.1
    contrast: 1.05
    levels_out_black: [0.01, 0.01, 0.02]
    vignette_amount: 0.45
    vignette_radius: 0.45
    vignette_softness: 0.6
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> tone.input
outputs:
  image: tone.output
  hdr: front.color
