"""Errors raised by :mod:`robot`."""


class RobotError(Exception):
    """Base class for all errors of the robot package."""
