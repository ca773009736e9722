"""Shipped data: fuzzy systems, scenarios."""
