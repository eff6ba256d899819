"""Whole jobs of the testbed (the paper's simulation section), built on the layers below."""
