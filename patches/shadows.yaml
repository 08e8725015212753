# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The demo scene with variance shadow maps from the sun (the VSMShadow module:
  shadow render + gaussian blur), shaded with PhongDirectional_MRT_VSM.
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1, ambient: [0.12, 0.12, 0.14]}
  shadow: {type: VSMShadow, size: 1024, radius: 2}
  front: {type: FillFront, shader: PhongDirectional_MRT_VSM, background: [0.02, 0.025, 0.035]}
links:
  - scene.scene -> shadow.scene
  - sun.light -> shadow.light
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - shadow.shadow -> front.shadow
outputs:
  image: front.color
  shadow_map: shadow.shadow
