"""Built-in GLSL shaders (package data)."""
