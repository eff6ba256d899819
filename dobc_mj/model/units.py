"""Physical constants shared by the package (one definition each)."""

__all__ = ["G"]

#: Standard gravity, m/s² (the unit "g" of ground-motion records and the storey weights m_i g).
G = 9.80665
