# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  Luminance adaptation the seed's way: the demo scene's log-average luminance is
  reduced to 1x1 on the GPU, read back by a Pipet (a stall each frame), split to a
  float and adapted; a FrameDelay carries last frame's value. The sun brightens and
  dims over four seconds; `luminance` follows it with eye-like lag. The adapted value
  is what a tone mapper's `luminance` pin takes. See it over four seconds:
  mre render luminance_pipet.yaml --frames 120 --output luminance -o lum.exr
settings: {size: [640, 360], fps: 30}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  wave: {type: LFO, period: 4, shape: square}
  brightness: {type: Math, op: multiply, b: 4}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], ambient: [0.05, 0.05, 0.06]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}
  average: {type: Luminance}
  pipet: {type: Pipet, pixels: [[0, 0]]}
  split: {type: Split}
  adapt: {type: Adaptation, speed_up: 3, speed_down: 1}
  last: {type: FrameDelay, initial: -1}
links:
  - wave.output -> brightness.a
  - brightness.output -> sun.intensity
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> average.input
  - average.output -> pipet.input
  - pipet.color -> split.input
  - split.x -> adapt.target
  - adapt.output -> last.input
  - last.output -> adapt.previous
outputs:
  image: front.color
  luminance: adapt.output
  average: split.x
