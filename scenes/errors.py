"""Errors raised by :mod:`scenes`."""


class SceneError(Exception):
    """Base class for all errors of the scenes package (unknown scene, missing mesh folder...)."""
