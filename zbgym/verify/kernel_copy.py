"""Copies of the step kernel made from kernels.py's source with edits: measuring instruments
(zbgym.verify.regions counts cycles in one, zbgym.verify.pair_pass takes parts out of others),
compiled afresh for each process and never cached, never a second kernel."""
from __future__ import annotations

import inspect
import types as pytypes

from ..dem import kernels


def edited_source(edits, what: str, counts=None) -> str:
    """kernels.py's source with each (anchor, replacement) of `edits` applied. Every anchor must
    occur as often as `counts` says (once by default); RuntimeError names the first that does
    not, so an instrument fails loudly when the kernel it measures has changed."""
    src = inspect.getsource(kernels)
    for n, (old, new) in enumerate(edits):
        want = 1 if counts is None else counts[n]
        if src.count(old) != want:
            raise RuntimeError(f"kernels.py changed: the {what}'s anchor {old.strip()[:60]!r} occurs "
                               f"{src.count(old)} times, not {want}; update the instrument")
        src = src.replace(old, new)
    return src


def compiled_copy(src: str, label: str):
    """The parallel kernel (run_steps_parallel) of an edited source, compiled without caching."""
    src = src.replace("from .", "from zbgym.dem.").replace("cache=True", "cache=False")
    module = pytypes.ModuleType("zbgym_" + label.replace(" ", "_"))
    exec(compile(src, f"<zbgym.verify: {label}, a copy of kernels.py>", "exec"), module.__dict__)
    return module.run_steps_parallel
