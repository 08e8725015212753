mre: 1
description: >
  Vignette: the demo objects on a plane, their edges pulled towards a dark blue.
  Try roundness 0 (the frame's ellipse), a larger softness, or amount 0 (the input).
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [30, 0, 30], color: [0.55, 0.55, 0.5]}
      - {primitive: sphere, radius: 0.8, translate: [0, 0.8, 0], color: [0.9, 0.4, 0.2]}
      - {primitive: box, size: [1, 1, 1], translate: [[-2, 0.5, -0.5], [2, 0.5, -0.5]], color: [0.3, 0.5, 0.9]}
  camera: {type: Camera, position: [0, 2.5, 6], target: [0, 0.6, 0], fov: 45}
  sun: {type: DirectionalLight, direction: [-0.4, -1, -0.5], intensity: 1.1, ambient: [0.15, 0.15, 0.18]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.6, 0.7, 0.9]}
  vignette: {type: Vignette, amount: 0.8, radius: 0.6, softness: 0.9, color: [0.02, 0.03, 0.08]}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> vignette.input
outputs:
  image: vignette.output
