"""pantry's world as a Gymnasium environment: `gymnasium.make("pantry/Rearrange-v0", n_objects=5)`.

Importing this module registers the id (or name it as "pantry.env:pantry/Rearrange-v0",
and gymnasium imports it). Needs the `gym` extra: pip install 'pantry[gym]'.
"""

from __future__ import annotations

import gymnasium

from pantry.env.rearrange import RearrangeEnv
from pantry.env.record import RecordMcap

ENV_ID = "pantry/Rearrange-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="pantry.env.rearrange:RearrangeEnv")

__all__ = ["ENV_ID", "RearrangeEnv", "RecordMcap"]
