# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  The demo scene: a ground plane, a corner of two walls with steps in it (concave
  corners for ambient occlusion), boxes, spheres, a torus and a cylinder.
nodes:
  objects:
    type: Scene
    objects:
      - {name: ground, primitive: plane, size: [24, 0, 24], color: [0.55, 0.55, 0.52], specular: [0.05, 0.05, 0.05], power: 8}
      - {name: wall_back, primitive: box, size: [8, 3, 0.3], translate: [0, 1.5, -3], color: [0.7, 0.68, 0.64], specular: [0.1, 0.1, 0.1]}
      - {name: wall_left, primitive: box, size: [0.3, 3, 6], translate: [-4, 1.5, 0], color: [0.7, 0.68, 0.64], specular: [0.1, 0.1, 0.1]}
      - name: steps
        primitive: box
        size: [1, 1, 1]
        translate: [[-3.0, 0.25, -2.35], [-3.0, 0.75, -2.35], [-2.0, 0.25, -2.35]]
        scale: [[1, 0.5, 1], [1, 0.5, 1], [1, 0.5, 1]]
        color: [0.75, 0.45, 0.3]
      - {name: box, primitive: box, size: [1.2, 1.2, 1.2], translate: [1.6, 0.6, -0.6], rotate: [0, 25, 0], color: [0.2, 0.35, 0.75], specular: [0.5, 0.5, 0.5], power: 40}
      - {name: sphere, primitive: sphere, radius: 0.8, segments: 64, translate: [-0.6, 0.8, 0.9], color: [0.8, 0.78, 0.75], specular: [0.8, 0.8, 0.8], power: 80}
      - {name: spheres, primitive: sphere, radius: 0.3, segments: 32, translate: [[2.8, 0.3, 1.4], [3.4, 0.3, 0.8], [3.1, 0.8, 1.1]], color: [0.85, 0.2, 0.15], power: 60}
      - {name: torus, primitive: torus, radius: 0.6, tube: 0.22, segments: 64, translate: [0.4, 0.22, 2.6], color: [0.9, 0.7, 0.2], specular: [0.9, 0.8, 0.5], power: 60}
      - {name: column, primitive: cylinder, radius: 0.35, height: 2.4, segments: 48, translate: [-2.4, 1.2, 1.2], color: [0.6, 0.62, 0.66]}
outputs:
  scene: objects.scene
