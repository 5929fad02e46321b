"""The studies' one error (a leaf: every module of hhr.studies and its clients may raise it)."""


class StudyError(RuntimeError):
    """A study that cannot run as asked (message says what and how to fix it)."""
