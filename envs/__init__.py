"""Gymnasium environments of dobc-mj, installed as :mod:`dobc_mj.envs`.

``import dobc_mj.envs`` registers them; ``gymnasium.make("dobc_mj.envs:dobc_mj/ShearFrame-v0")`` imports
this module itself, so no separate import line is needed.
"""

import gymnasium

ENV_IDS = ("dobc_mj/ShearFrame-v0",)

if "dobc_mj/ShearFrame-v0" not in gymnasium.registry:
    gymnasium.register(id="dobc_mj/ShearFrame-v0", entry_point="dobc_mj.envs.shear_frame_v0:ShearFrameEnv",
                       vector_entry_point="dobc_mj.envs.shear_frame_vector:ShearFrameVectorEnv")

__all__ = ["ENV_IDS"]
