"""The one place that makes a HiGHS object: highspy's core class ``_Highs`` if it is there, else ``highspy.Highs``.

``highspy.Highs`` (the public class) is ``_Highs`` plus Python callbacks, keyboard-interrupt handling and a
banner that HiGHS prints on stdout when the first one is made (which would corrupt ``--json`` output). The
core class — ``highspy._core._Highs``, not a public API — has the same solver methods without those, so
:func:`new_highs` returns one when it is importable and is still the base of ``highspy.Highs`` (that is what
guarantees the methods are the ones :mod:`swarm_alloc.tp.highs` calls). Otherwise it returns a public
``highspy.Highs`` made with the process's stdout silenced for the banner.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import highspy

__all__ = ["new_highs", "private_core", "public_highs"]


def private_core() -> type[Any] | None:
    """highspy's core class if it is importable and ``highspy.Highs`` is still built on it, else None."""
    try:
        from highspy._core import _Highs
    except ImportError:
        return None
    if not isinstance(_Highs, type) or not issubclass(highspy.Highs, _Highs):
        return None
    core: type[Any] = _Highs
    return core


@contextmanager
def _stdout_silenced() -> Iterator[None]:
    """File descriptor 1 on the null device for the block (HiGHS writes its banner from C++, not via sys.stdout)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no stdout at all: nothing to protect
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def public_highs() -> Any:
    """A public ``highspy.Highs`` with its output off, made without letting its banner reach stdout."""
    with _stdout_silenced():
        h = highspy.Highs()  # type: ignore[no-untyped-call]  # highspy's Python layer has no annotations
    h.setOptionValue("output_flag", False)
    return h


def _core_factory() -> Callable[[], Any]:
    core = private_core()
    if core is None:
        return public_highs

    def new_core() -> Any:
        h = core()
        h.setOptionValue("output_flag", False)
        return h

    return new_core


#: a fresh HiGHS object with its output off (the core class when usable, else the public one); chosen at import
new_highs: Callable[[], Any] = _core_factory()
