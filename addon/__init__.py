"""Blender side of Space-Time Sketch: bpy adapters, batch conversion, previews, the sketch session.

Sub-packages: :mod:`.bridge` (bpy I/O), :mod:`.batch` (API, converter, ``stc``),
:mod:`.preview` (headless pictures), :mod:`.sketch` (the interactive session);
:mod:`.registration` registers everything. Nothing here imports ``bpy`` when the
package itself is imported, so ``stc inspect`` and the pure core work without Blender.
"""
