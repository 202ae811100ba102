"""Headless previews: renders with overlays, contact sheets, GIFs."""
