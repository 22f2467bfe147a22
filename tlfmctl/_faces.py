"""What a package's face (its ``__init__``) does besides re-exporting its rooms' names."""


def own_public_classes(namespace):
    """Give the public classes of a package's rooms the face's path as their
    ``__module__`` (in tracebacks, reprs and pickles users see the path they import them
    by, as numpy's classes do); `namespace` is the face's ``globals()``, whose ``__all__``
    lists them. The API reference documents the face's names."""
    face = namespace["__name__"]
    for name in namespace["__all__"]:
        obj = namespace[name]
        if isinstance(obj, type) and obj.__module__.startswith(face + "."):
            obj.__module__ = face
