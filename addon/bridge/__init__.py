"""bpy adapters: version differences, rig/view/Grease Pencil/action I/O."""
