"""Quasi-linear pilot models (SPEC §6-§7), their theory, and identification (SPEC §9)."""
