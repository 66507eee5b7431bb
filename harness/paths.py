"""Where the shipped data lives: the object assets and the protocol files.

In a checkout they sit beside the package (``assets/``, ``protocols/``); an installed wheel puts
them under ``<prefix>/share/grasp-harness/`` (``pyproject.toml``'s data files), so a
non-editable install runs from any folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

from harness.contract import HarnessError

_CHECKOUT = Path(__file__).resolve().parent.parent
_INSTALLED = Path(sys.prefix) / "share" / "grasp-harness"


def shipped(name: str) -> Path:
    """The shipped folder ``name`` (``assets`` or ``protocols``): the checkout's when the package runs
    from one (its ``pyproject.toml`` beside the package), else the installed copy."""
    roots = [_CHECKOUT] if (_CHECKOUT / "pyproject.toml").is_file() else []
    for root in [*roots, _INSTALLED]:
        if (root / name).is_dir():
            return root / name
    raise HarnessError(f"the shipped {name}/ folder is in neither {_CHECKOUT} nor {_INSTALLED}: reinstall the "
                       "package (pip install .) or run from a checkout")
