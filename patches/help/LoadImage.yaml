# yaml-language-server: $schema=../mre-patch.schema.json
mre: 1
description: >
  LoadImage: reads a PNG, JPEG, EXR or HDR file (sRGB-decoded when 8-bit); here the
  small checker that ships beside this patch.
settings: {size: [320, 180]}
nodes:
  image: {type: LoadImage, path: assets/checker.png}
  blur: {type: Blur, radius: 1}
links:
  - image.output -> blur.input
outputs:
  image: blur.output
  size: image.size
