# yaml-language-server: $schema=mre-patch.schema.json
mre: 1
description: >
  The whole engine (patches/mre.yaml, used as a module) with the camera orbiting the
  demo scene once every 8 seconds. Turning towards the sun and away from it changes
  the scene's brightness, and the luminance adaptation follows it with an eye's lag;
  the shadow map and the sky render once, on frame 0 (the camera is all that moves).
  mre render patches/mre_orbit.yaml --frames 0:60 -o frames/out_####.png
settings: {size: [640, 360], fps: 30}
nodes:
  turn: {type: LFO, period: 8, shape: ramp, phase: 0.11}
  cos: {type: Math, op: cos}
  sin: {type: Math, op: sin}
  x: {type: Math, op: multiply, b: 11.4}
  z: {type: Math, op: multiply, b: 11.4}
  eye: {type: Vector, y: 4.5}
  engine: {type: mre.yaml}
links:
  - turn.output -> cos.a
  - turn.output -> sin.a
  - cos.output -> x.a
  - sin.output -> z.a
  - x.output -> eye.x
  - z.output -> eye.z
  - eye.xyz -> engine.camera_position
outputs:
  image: engine.image
  luminance: engine.luminance
