"""The shipped policy, as package data (found through the package, so a wheel install has it too).

``kr500.npz``: the policy file (``jaxmca.deploy.policy_file``); ``kr500.json``: where it came from
(``python -m jaxmca.export --provenance``); ``kr500.md``: its model card.
"""

from __future__ import annotations

import importlib.resources

SHIPPED_POLICY = str(importlib.resources.files(__name__) / "kr500.npz")
"""The shipped KR 500 policy file (path)."""
SHIPPED_PROVENANCE = str(importlib.resources.files(__name__) / "kr500.json")
"""Its provenance record (path)."""
