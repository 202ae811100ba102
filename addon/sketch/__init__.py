"""The interactive session: properties, session state, handlers, overlay, keymap."""
