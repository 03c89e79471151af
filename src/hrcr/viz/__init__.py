"""Figures, animation and 3D scenes."""
