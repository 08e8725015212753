"""Shipped patches: the default mre.yaml and examples (package data)."""
