"""Errors raised by :mod:`ranet`. Every user-facing problem derives from :class:`RanetError`."""


class RanetError(Exception):
    """Base class for all errors of the ranet package (bad checkpoint, bad dataset, bad shape...)."""
