# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The demo scene in height fog lit by the sun: exp_sun glow towards the sun is
  not shown here (the sun is behind the camera); try --set fog.technique=exp_sun
  with the camera turned towards it, or technique exp for plain distance fog.
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1, ambient: [0.12, 0.12, 0.14]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}
  fog: {type: Fog, technique: exp_height, density: 0.15, height_falloff: 1.5, height_base: 0.0, start: 4.0,
        fog_color: [0.3, 0.33, 0.4], max_opacity: 0.95}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> fog.color
  - front.position -> fog.position
  - camera.camera -> fog.camera
  - sun.light -> fog.sun
outputs:
  image: fog.output
  color: front.color
