# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  VSMShadow (module): shadow render + blur in one node; link its shadow into a
  FillFront whose objects use a *_MRT_VSM shader.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [12, 0, 12], color: [0.5, 0.5, 0.48]}
      - {primitive: sphere, radius: 0.7, segments: 48, translate: [-0.7, 0.7, 0], color: [0.85, 0.45, 0.3], power: 40}
      - {primitive: box, size: [0.9, 0.9, 0.9], translate: [0.9, 0.45, -0.5], rotate: [0, 30, 0], color: [0.3, 0.45, 0.85]}
  camera: {type: Camera, position: [2.5, 2.2, 4], target: [0, 0.5, 0], fov: 45}
  sun: {type: DirectionalLight, direction: [-0.5, -1, -0.4], intensity: 1.2, ambient: [0.15, 0.15, 0.18]}
  shadow: {type: VSMShadow, size: 512, radius: 2}
  front: {type: FillFront, shader: PhongDirectional_MRT_VSM, background: [0.3, 0.4, 0.55]}  # a blue-grey sky where nothing is drawn (black would hide the silhouettes)
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - scene.scene -> shadow.scene
  - sun.light -> shadow.light
  - shadow.shadow -> front.shadow
outputs:
  image: front.color
