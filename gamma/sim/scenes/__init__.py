"""Generated scenes: object library, room and episode generator, plain episode types."""
