"""Gymnasium environments of dobc-mj. ``import envs`` (or ``import dobc_mj``) registers them."""

import dobc_mj  # noqa: F401  (registers dobc_mj/ShearFrame-v0)
