"""Stroke and shot files: one reader per format, behind one suffix table."""
