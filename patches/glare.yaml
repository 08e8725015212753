# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  Glare on the demo scene: a glowing sphere (Constant_MRT, colour 20) and the sun's
  highlights bloom and throw four streaks. Render the added light alone with
  --output glare.
settings: {size: [640, 360]}
nodes:
  demo: {type: DemoScene}
  lamp:
    type: Scene
    objects:
      - {name: lamp, primitive: sphere, radius: 0.25, segments: 32, translate: [1.2, 1.9, 0.4], shader: Constant_MRT, color: [20, 17, 12]}
  scene: {type: Group}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1, ambient: [0.12, 0.12, 0.14]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}
  glare: {type: Glare, threshold: 1.5, intensity: 0.08, streak_intensity: 0.06}
links:
  - demo.scene -> scene.input1
  - lamp.scene -> scene.input2
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> glare.input
outputs:
  image: glare.output
  glare: glare.glare
  color: front.color
