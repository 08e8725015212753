# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  ToneMapping that stays on the GPU: the log-average luminance (a 1x1 texture) is
  adapted by one tiny pass, a FrameDelay carries the 1x1 texture to the next frame,
  and ToneMap samples it in its one pass (Hable filmic curve, colour correction,
  vignette): nothing is read back, nothing stalls. The output is display-referred
  with luma in alpha, ready for FXAA. (Sequences on Ray in exact mode need
  ToneMapping, whose state is a number.)
nodes:
  average: {type: Luminance}
  adapt: {type: Adaptation, speed_up: 3, speed_down: 1.5}
  last: {type: FrameDelay, initial: -1}
  tone: {type: ToneMap, curve: hable}
links:
  - average.output -> adapt.target
  - adapt.output -> last.input
  - last.output -> adapt.previous
  - adapt.output -> tone.luminance_texture
inputs:
  input: [average.input, tone.input]
  speed_up: adapt.speed_up
  speed_down: adapt.speed_down
  minimum: adapt.minimum
  maximum: adapt.maximum
  auto_exposure: tone.auto_exposure
  key: tone.key
  ev: tone.ev
  curve: tone.curve
  hable_white: tone.hable_white
  hable_exposure_bias: tone.hable_exposure_bias
  hue_shift: tone.hue_shift
  saturation: tone.saturation
  value: tone.value
  contrast: tone.contrast
  levels_in_black: tone.levels_in_black
  levels_in_white: tone.levels_in_white
  levels_gamma: tone.levels_gamma
  levels_out_black: tone.levels_out_black
  levels_out_white: tone.levels_out_white
  vignette_amount: tone.vignette_amount
  vignette_radius: tone.vignette_radius
  vignette_softness: tone.vignette_softness
  vignette_roundness: tone.vignette_roundness
  vignette_color: tone.vignette_color
outputs:
  output: tone.output
  luminance: adapt.output
