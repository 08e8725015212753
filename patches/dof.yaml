# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The demo scene through a physical lens: 135 mm at f/1.2 focused on the sphere
  (11 units away, the scene is in metres). The torus in front and the walls
  behind blur; the coc output shows the signed circle of confusion.
settings: {size: [640, 360]}
nodes:
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  sun: {type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1, ambient: [0.12, 0.12, 0.14]}
  front: {type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}
  dof: {type: DoF, mode: physical, focus_distance: 11.5, focal_length: 135, f_number: 1.2, sensor_height: 24,
        max_radius: 24}
links:
  - scene.scene -> front.scene
  - camera.camera -> front.camera
  - sun.light -> front.light
  - front.color -> dof.color
  - front.position -> dof.position
outputs:
  image: dof.output
  coc: dof.coc
