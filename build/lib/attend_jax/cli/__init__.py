"""Command-line entry points (``attend-train``, ``attend-evaluate``, ...; ``scripts/*.py`` are thin wrappers of
the same ``main`` functions).  ``common`` holds the shared plumbing: one-line errors, the protocol flags."""
