"""Strokes: the drawn samples, their parameterisations, roles and placement."""
