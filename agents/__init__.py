"""Pilots: the operators whose commands a shield filters."""
