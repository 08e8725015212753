# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  Time: the frame number and the seconds (frame / fps, times speed); here the seconds
  are the exposure of a checker, so it brightens by 2 stops a second. One frame (0
  stops) by default; render a sequence to see the ramp:
  mre render Time.yaml -o t.png --frames 30.
settings: {size: [320, 180]}
nodes:
  time: {type: Time, speed: 2}        # seconds run twice as fast: 2 at frame 30 (30 fps)
  # dark cells (0.05 and 0.2), so that 2 stops brighter (x 4) still stays below white
  checker: {type: Pattern, color_b: [0.2, 0.2, 0.2]}
  exposure: {type: Exposure}
links:
  - time.seconds -> exposure.stops
  - checker.output -> exposure.input
outputs:
  image: exposure.output
