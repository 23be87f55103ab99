"""The shipped checkpoints of the learned rows (``madl.pt``, ``qmix.pt``, with their
training records; see the README beside them). A package so that code reaches them by
import, through :mod:`importlib.resources`, and the dependency is one the layout check
sees. Importing it imports nothing (torch included)."""
