# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  Luminance adaptation that stays on the GPU: the demo scene's log-average luminance
  (a 1x1 texture) is adapted by one tiny pass, and a FrameDelay carries the 1x1
  texture to the next frame; nothing is read back, nothing stalls. The sun brightens
  and dims over four seconds; `luminance` (1x1, value in .r) is what a tone mapper's
  `luminance_texture` pin takes. See it over four seconds:
  mre render luminance_gpu.yaml --frames 120 --output luminance -o lum.exr
settings: {size: [640, 360], fps: 30}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  wave: {type: LFO, period: 4, shape: square}
  brightness: {type: Math, op: multiply, b: 4}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], ambient: [0.05, 0.05, 0.06]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}
  average: {type: Luminance}
  adapt: {type: Adaptation, speed_up: 3, speed_down: 1}
  last: {type: FrameDelay, initial: -1}
links:
  - wave.output -> brightness.a
  - brightness.output -> sun.intensity
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> average.input
  - average.output -> adapt.target
  - adapt.output -> last.input
  - last.output -> adapt.previous
outputs:
  image: front.color
  luminance: adapt.output
  average: average.output
