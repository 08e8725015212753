# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  SSAO: ambient occlusion from the position and normal buffers (1 = open, darker =
  occluded): a room corner with a box pushed into it and a ball resting on the floor,
  so that the creases and the contact points darken. The AO is shown a quarter stop
  darker, so that open surfaces read as light grey, not white. Try technique:
  horizon, radius, samples, intensity; the second output is the lit colour.
settings: {size: [320, 180]}
nodes:
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [12, 0, 12], color: [0.5, 0.5, 0.48]}                             # floor
      - {primitive: box, size: [6, 3, 0.2], translate: [0, 1.5, -1.6], color: [0.6, 0.6, 0.6]}        # back wall
      - {primitive: box, size: [0.2, 3, 6], translate: [-2.0, 1.5, 0], color: [0.6, 0.6, 0.6]}        # side wall
      - {primitive: box, size: [0.9, 0.9, 0.9], translate: [-1.4, 0.45, -1.05], color: [0.3, 0.45, 0.85]}  # box in the corner
      - {primitive: sphere, radius: 0.6, segments: 48, translate: [0.3, 0.6, -0.2], color: [0.85, 0.45, 0.3]}  # ball on the floor
  camera: {type: Camera, position: [1.6, 2.4, 3.0], target: [-0.6, 0.5, -0.8], fov: 50}
  sun: {type: DirectionalLight, direction: [-0.5, -1, -0.4], intensity: 1.2, ambient: [0.15, 0.15, 0.18]}
  front: {type: FillFront}
  # radius: how far to look for occluders (world units); intensity and power deepen the AO
  ao: {type: SSAO, radius: 0.8, intensity: 1.5, power: 1.5}
  shown: {type: Exposure, stops: -0.25}   # display only: open (1.0) becomes 0.84
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.position -> ao.position
  - front.normal -> ao.normal
  - camera.camera -> ao.camera
  - front.back -> ao.back       # the solids' far sides: how thick occluders are (else guessed)
  - ao.ao -> shown.input
outputs:
  ao: shown.output
  raw_ao: ao.ao
  color: front.color
