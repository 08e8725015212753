"""Shipped module patches, usable as node types by name (package data)."""
