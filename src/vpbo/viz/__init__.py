"""Figures and HTML tables of the domain objects; the domain never imports this package."""
