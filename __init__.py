"""Blender extension entry point: hands registration over to :mod:`addon`.

The repository root is the extension package (``blender_manifest.toml`` lives here); the
add-on itself is the ``addon/`` subpackage, the core the ``mocap_core/`` subpackage.
"""


def register():
    """Register the add-on's classes and properties (Blender calls this on enable)."""
    from .addon import register as register_addon

    register_addon()


def unregister():
    """Unregister everything :func:`register` registered (Blender calls this on disable)."""
    from .addon import unregister as unregister_addon

    unregister_addon()
