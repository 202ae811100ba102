"""Dynamic lines of action (paper §4): the surface x(s, t) and one module per kind."""
