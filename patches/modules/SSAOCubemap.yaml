# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  The seed's "SSAO and Cubemap Illumination" module: ambient occlusion from the
  position and normal buffers (and FillFront's back faces, linked into back, for how
  thick occluders are), then ambient light from a cube map by the normal,
  scaled by the occlusion. Pixels whose GI flag is 0 are left alone. Link
  FillFront's ambient into ambient and its PBR materials' own ambient light
  (their environment, weighted as authored) is occluded in place of the formula's.
nodes:
  ssao: {type: SSAO}
  light: {type: CubemapIllumination}
links:
  - ssao.ao -> light.ao
inputs:
  color: light.color
  position: [ssao.position, light.position]
  normal: [ssao.normal, light.normal]
  camera: [ssao.camera, light.camera]
  back: ssao.back
  cubemap: light.cubemap
  ambient: light.ambient
  technique: ssao.technique
  radius: ssao.radius
  directions: ssao.directions
  steps: ssao.steps
  samples: ssao.samples
  sample_steps: ssao.sample_steps
  resolution: ssao.resolution
  blur: ssao.blur
  intensity: ssao.intensity
  diffuse: light.diffuse
  specular: light.specular
  roughness: light.roughness
  ao_strength: light.ao_strength
outputs:
  color: light.output
  ao: ssao.ao
