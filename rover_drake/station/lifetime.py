"""Keeping Python LeafSystems collectable: `weak_callback` and the `__slots__ = ()` rule.

With pydrake 1.51.1 on CPython 3.11 a Diagram that holds a Python LeafSystem subclass is never freed (about 10 MB
per station build: the plant, SceneGraph and render engine go with it) for two reasons, both fixed here:

1. A subclass without `__slots__` gets a second instance `__dict__` beside the managed one that pybind11's
   `dynamic_attr` base already has, and the garbage collector cannot break any reference cycle through such an
   instance. pydrake ties every system to its DiagramBuilder and to its Python port objects with visible cycles
   (`ref_cycle`), so every such system is in a cycle. Declaring `__slots__ = ()` in the subclass (its attributes
   then live in the base's dict) makes those cycles collectable.
2. A bound method handed to `Declare*OutputPort` or `Declare*Event` is stored in C++ and holds `self`: a cycle
   `self -> C++ system -> callback -> self` that the collector cannot see (drake issues #23930, #24162). Pass
   `weak_callback(self._method)` instead: the C++ side then holds the method only weakly; the system itself is
   kept alive by its Diagram.
"""

from __future__ import annotations

import weakref


def weak_callback(method):
    """A plain function calling the bound `method` through a weak reference to its object."""
    ref = weakref.WeakMethod(method)
    name = getattr(method, "__qualname__", repr(method))

    def call(*args):
        bound = ref()
        if bound is None:
            raise RuntimeError(f"{name} called after its system was freed")
        return bound(*args)

    call.__qualname__ = f"weak_callback({name})"
    return call
