"""Scoring runs: the ASCE benchmark criteria and the comparison suite (episodes, their execution, tables)."""
