# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  The seed's "Tone Mapping" module: the HDR image's log-average luminance is reduced
  to 1x1 on the GPU and read back by a Pipet, adapted over time (a FrameDelay carries
  last frame's value, so adaptation is a scalar recurrence), and fed to ToneMap:
  Hable filmic curve, colour correction and vignette in one pass. The output is
  display-referred with luma in alpha, ready for FXAA. ToneMappingGPU does the same
  without reading anything back.
nodes:
  average: {type: Luminance}
  pipet: {type: Pipet, pixels: [[0, 0]]}
  split: {type: Split}
  adapt: {type: Adaptation, speed_up: 3, speed_down: 1.5}
  last: {type: FrameDelay, initial: -1}
  tone: {type: ToneMap, curve: hable}
links:
  - average.output -> pipet.input
  - pipet.color -> split.input
  - split.x -> adapt.target
  - adapt.output -> last.input
  - last.output -> adapt.previous
  - adapt.output -> tone.luminance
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
