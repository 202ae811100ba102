"""Headless work: the Python API, file conversion, the ``stc`` command, the demo."""
