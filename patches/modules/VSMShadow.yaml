# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  The seed's "VSM ShadowMap" module: the scene's depth moments rendered from the
  light, then blurred to soften the shadow edges. Link its shadow output into a
  FillFront's shadow pin and give the objects *_MRT_VSM shaders.
nodes:
  render: {type: VSMShadowMap, size: 1024, format: rg32f}
  blur: {type: Blur, technique: gaussian, radius: 2}
links:
  - render.moments -> blur.input
inputs:
  scene: render.scene
  light: render.light
  size: render.size
  format: render.format
  bias: render.bias
  technique: blur.technique
  radius: blur.radius
outputs:
  shadow: blur.output
