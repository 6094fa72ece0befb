"""Errors a user can cause. The CLI prints them on one line and exits with status 2."""


class ScenarioError(ValueError):
    """A scenario (file, field or override) that cannot be run, with a one-line reason.

    ``errors`` holds every problem found (``str(error)`` is the first), so ``mav2d check``
    can report them all.
    """

    def __init__(self, message: str, errors: list[str] | None = None) -> None:
        super().__init__(message)
        self.errors = errors if errors else [message]
