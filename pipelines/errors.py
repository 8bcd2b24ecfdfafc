"""The base of every user-facing error raised by the pipelines library.

Each library sub-package derives its own error from :class:`PipelineError` (``PickingError``, ``LogError``,
``BatchError``, ``DatasetError``, ``StudyError``); the entry points (:mod:`pipelines._cli`) turn any of them
into one line on stderr and exit code 2.
"""


class PipelineError(Exception):
    """A user mistake detected by the pipelines (bad value, missing or unwritable file...)."""
