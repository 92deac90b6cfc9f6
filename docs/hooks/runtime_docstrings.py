"""griffe extension: the docstring of a class that assigns ``__doc__`` in its body.

``SoftContactEnv`` and ``SoftContactVectorEnv`` build their docstrings from a shared table
(``__doc__ = "..." + _DOC_TABLE``), which griffe's static analysis cannot evaluate. For such a
class this extension imports the module and takes the runtime ``__doc__``.
"""

from __future__ import annotations

import importlib
import inspect

import griffe


class RuntimeDocstrings(griffe.Extension):
    def on_class_members(self, *, node, cls: griffe.Class, agent, **kwargs) -> None:
        if cls.docstring is not None or "__doc__" not in cls.members:
            return
        runtime = importlib.import_module(cls.module.path)
        for part in cls.path[len(cls.module.path) + 1 :].split("."):
            runtime = getattr(runtime, part)
        doc = inspect.cleandoc(runtime.__doc__ or "")
        if doc:
            cls.docstring = griffe.Docstring(doc, parent=cls)
        del cls.members["__doc__"]
