"""The base of every user-facing error raised by the pipelines library.

Each library sub-package derives its own error from :class:`PipelineError` (``PickingError``, ``LogError``,
``BatchError``, ``DatasetError``, ``StudyError``); the entry points (:mod:`pipelines._cli`) turn any of them
into one line on stderr and exit code 2.
"""


from ranet.errors import RanetError
from robot.errors import RobotError
from scenes.errors import SceneError


class PipelineError(Exception):
    """A user mistake detected by the pipelines (bad value, missing or unwritable file...)."""


# Every package's user-facing error: what the entry points turn into one line and exit code 2, and what a batch's
# worker reports as the round's error instead of a traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (PipelineError, RanetError, RobotError, SceneError)
