# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The whole engine, the seed's pipeline in its order on the demo scene: the MRT front
  pass with VSM shadows -> SSAO and cube-map illumination -> fog -> depth of field ->
  glare -> tone mapping (luminance, adaptation, filmic curve, colour correction,
  vignette) -> FXAA. The first nodes are the patch's knobs (as vvvv's IOBoxes at the
  top of a patch): `mre render --set exposure.value=1` re-runs nothing but the tone map
  and FXAA. The patch exposes them (and the camera) as inputs, so it is a module too:
  patches/mre_orbit.yaml animates its camera. Every pass shows in the picture: a low sun
  glows in the fog, the background and the near spheres are out of focus, the sphere's
  highlight blooms and streaks (tests/test_default_patch.py switches each pass off).
settings: {size: [640, 360], fps: 30}
nodes:
  # -- knobs -----------------------------------------------------------------------------
  exposure: {type: Value, value: 0.0}        # tone map: stops added to the adapted exposure
  fog_density: {type: Value, value: 0.012}   # fog: extinction per world unit
  focus: {type: Value, value: 11.5}          # depth of field: the sharp distance
  bloom: {type: Value, value: 0.25}          # glare: bloom strength
  vignette: {type: Value, value: 0.3}        # tone map: vignette strength
  # -- scene -------------------------------------------------------------------------------
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [0.8, -0.75, -0.35], intensity: 3.2, color: [1.0, 0.9, 0.75],
        ambient: [0, 0, 0]}
  sky: {type: Cubemap, source: sky, size: 64, sun_direction: [0.8, -0.75, -0.35], intensity: 0.3}
  # -- the pipeline --------------------------------------------------------------------------
  shadow: {type: VSMShadow, size: 1024, radius: 2}
  front: {type: FillFront, shader: PhongDirectional_MRT_VSM, background: [0.45, 0.6, 0.95]}
  gi: {type: SSAOCubemap, radius: 0.6, diffuse: [0.6, 0.6, 0.6], specular: 0.04}
  fog: {type: Fog, technique: exp_sun, fog_color: [0.45, 0.55, 0.75], start: 4, sun_strength: 1.0, sun_power: 4}
  dof: {type: DoF, mode: artist, focus_range: 1, max_radius: 24}
  glare: {type: Glare, threshold: 0.8, streaks: 4, streak_intensity: 0.2}
  tonemap: {type: ToneMapping, key: 0.4, saturation: 1.25, contrast: 1.1}
  fxaa: {type: FXAA, preset: high}
links:
  - scene.scene -> shadow.scene
  - sun.light -> shadow.light
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - shadow.shadow -> front.shadow
  - front.color -> gi.color
  - front.position -> gi.position
  - front.normal -> gi.normal
  - front.back -> gi.back
  - camera.camera -> gi.camera
  - sky.cubemap -> gi.cubemap
  - gi.color -> fog.color
  - front.position -> fog.position
  - camera.camera -> fog.camera
  - sun.light -> fog.sun
  - fog_density.output -> fog.density
  - fog.output -> dof.color
  - front.position -> dof.position
  - focus.output -> dof.focus_distance
  - dof.output -> glare.input
  - bloom.output -> glare.intensity
  - glare.output -> tonemap.input
  - exposure.output -> tonemap.ev
  - vignette.output -> tonemap.vignette_amount
  - tonemap.output -> fxaa.input
inputs:
  camera_position: camera.position
  camera_target: camera.target
  exposure: exposure.value
  fog_density: fog_density.value
  focus: focus.value
  bloom: bloom.value
  vignette: vignette.value
outputs:
  image: fxaa.output
  color: front.color
  position: front.position
  normal: front.normal
  shadow_map: shadow.shadow
  ao: gi.ao
  lit: gi.color
  fog: fog.output
  dof: dof.output
  glare: glare.output
  tonemap: tonemap.output
  luminance: tonemap.luminance
