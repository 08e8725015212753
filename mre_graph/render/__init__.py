"""Render helpers the built-in nodes share (not the engine core): scene values and
transforms, CPU geometry and mesh files, environment maps, drawing scenes, shadow spaces."""
