"""Identification: fit the test-bed profile of the plant to a rig's own bags (docs/identification.md)."""
