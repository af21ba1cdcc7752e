"""The shipped policies, as package data (found through the package, so a wheel install has them too).

``kr500.npz``: the policy file (``jaxmca.deploy.policy_file``); ``kr500.json``: where it came from
(``python -m jaxmca.export --provenance``); ``kr500.md``: its model card. ``kr500_shaped.*``: the same for the
shaped-washout variant (a network that shapes the perception-tuned washout's input; ``jaxmca.shaped_mca.load_mca``).
"""

from __future__ import annotations

import importlib.resources

SHIPPED_POLICY = str(importlib.resources.files(__name__) / "kr500.npz")
"""The shipped KR 500 policy file (path)."""
SHIPPED_PROVENANCE = str(importlib.resources.files(__name__) / "kr500.json")
"""Its provenance record (path)."""
SHIPPED_SHAPED_POLICY = str(importlib.resources.files(__name__) / "kr500_shaped.npz")
"""The shipped shaped-washout policy file (path; ``jaxmca.shaped_mca.load_mca`` loads it)."""
