"""Imported first by every bench script: ``harness`` and ``policies`` then come from the checkout the
script lies in, not from wherever the environment installed them. Without it, a script run from a
second worktree silently times the editable install's code (the first worktree's).

A script's ``--tree`` (:func:`use_tree`) then puts another checkout before this one. It also holds NumPy's
and OpenBLAS's kernels where the harness does (``harness/arithmetic.py``), before the script loads NumPy, so
that its rows are the harness's own runs' on a CPU with AVX-512 too, whichever checkout it then imports.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def use_tree(tree: Path) -> None:
    """Import ``harness`` and ``policies`` from ``tree``: first on the path, and an editable install's
    import hook (which would otherwise win over the path) set aside."""
    sys.meta_path[:] = [f for f in sys.meta_path if "__editable__" not in getattr(f, "__module__", "")
                        and "__editable__" not in getattr(f, "__name__", "")]
    sys.path.insert(0, str(Path(tree).resolve()))


def _hold_arithmetic() -> None:
    """``harness.arithmetic.configure`` from this checkout's file, without importing ``harness`` (which
    would come before ``--tree``'s)."""
    spec = importlib.util.spec_from_file_location("_own_checkout_arithmetic", ROOT / "harness" / "arithmetic.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.configure()


_hold_arithmetic()
if "harness" in sys.modules and not Path(sys.modules["harness"].__file__ or "").resolve().is_relative_to(ROOT):
    raise ImportError(f"harness was imported from {sys.modules['harness'].__file__} before bench/own_checkout.py "
                      f"could put {ROOT} first: import own_checkout before harness")
use_tree(ROOT)
