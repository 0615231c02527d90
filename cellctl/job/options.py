"""What a run of :func:`cellctl.job.runner.run_stream` is asked to do (:class:`StreamOptions`, checked
against each other and the program before anything is opened, :func:`check_options`). Times s."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cellctl.errors import ConfigError


@dataclass(frozen=True)
class StreamOptions:
    """How to run the program. ``journal``: job folder (enables ``resume``); ``resume_from``: with
    ``resume``, restart at this source line (GRBL); ``report``: JSON file written whatever happens;
    ``quiet``: no progress lines; ``estimate``: pre-flight run-time estimate; ``echo``: where operator
    messages go (progress, warnings, check errors, the resume decision), default none."""

    check: bool = False
    journal: Path | None = None
    resume: bool = False
    resume_from: int | None = None
    report: Path | None = None
    quiet: bool = True
    estimate: bool = True
    echo: Callable[[str], None] | None = None


def check_options(prog: Path, opts: StreamOptions) -> None:
    """The program exists and the options agree with each other; :class:`ConfigError` otherwise."""
    if not prog.is_file():
        raise ConfigError(f"{prog}: no such G-code file")
    if opts.resume and opts.journal is None:
        raise ConfigError("--resume needs --journal DIR")
    if opts.resume_from is not None and not opts.resume:
        raise ConfigError("--resume-from needs --resume")
    if opts.check and opts.resume:
        raise ConfigError("--check moves nothing: there is nothing to resume (drop --resume)")


__all__ = ["StreamOptions", "check_options"]
