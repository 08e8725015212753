# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  DoF: depth of field from FillFront's colour and position buffers. A row of
  spheres recedes from the camera; the focus is on the third. The near ones blur
  over the sharp one, the far ones melt into the wall, and the bright little
  spheres at the back become bokeh discs. Try mode physical, or resolution full.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: box, size: [40, 20, 0.2], translate: [0, 0, -14], color: [0.2, 0.25, 0.35]}
      - {primitive: sphere, radius: 0.5, segments: 32, translate: [[-2.2, 0, -1.5], [-1.2, 0, -3], [0, 0, -5], [1.3, 0, -8], [2.8, 0, -12]], color: [0.9, 0.5, 0.2]}
      - {primitive: sphere, radius: 0.06, translate: [[-3, 1.6, -13], [-1, 2, -13], [1.5, 1.8, -13], [3.5, 2.2, -13]], color: [30, 28, 20]}
  camera: {type: Camera, position: [0, 0.6, 2], target: [0, 0, -5], fov: 45}
  sun: {type: DirectionalLight, direction: [-0.4, -1, -0.6], intensity: 1.2, ambient: [0.1, 0.1, 0.12]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.02, 0.03]}
  dof: {type: DoF, mode: artist, focus_distance: 7.0, focus_range: 0.3, max_radius: 12}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> dof.color
  - front.position -> dof.position
outputs:
  image: dof.output
  coc: dof.coc
