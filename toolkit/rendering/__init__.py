"""Rendering trial images."""
