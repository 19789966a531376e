"""carrynet's version, in a module of its own so that any layer can read it without import
order mattering."""

__version__ = "0.2.0"
