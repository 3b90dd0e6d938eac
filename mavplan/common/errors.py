"""The one exception tree of mavplan, and the exit code of each branch.

The core raises these and never prints; the CLI catches `MavplanError`,
prints ``mavplan: error: <message>`` on one line and exits with
``exc.exit_code``.  The README's table of exit codes is this file.

    0   success
    1   unexpected internal error (a bug: please report it)
    2   bad input: scenario file, command-line usage
    3   malformed mission file (.waypoints, .plan, ...), parameter file or mission assumptions file
    4   no feasible path: the planner could not meet the bound
    5   file system error (cannot read or write a file)
    6   environment error: the worker pool or cluster was lost or ran out of time
    10  no heartbeat from the vehicle within the timeout, or the link cannot be
        opened (port in use, no such serial device)
    11  the link timed out in the middle of a mission transfer
    12  the vehicle rejected the mission (MAV_MISSION_RESULT named)
    13  read-back mismatch: the vehicle holds something else than was sent
    14  verification failed: Monte Carlo or live flight broke the promise
    15  the vehicle refused a command (COMMAND_ACK not ACCEPTED, e.g. ARM refused)
    16  the flight did not end within its time limit
    17  the vehicle is not set up for what was asked: its parameters contradict what the mission's plan
        assumed (the preflight check, nothing uploaded), or tower fixes asked for a vehicle that is not a
        simulator, or whose GPS does not take MAVLink input
    130 interrupted (Ctrl-C), printed as ``mavplan: interrupted``
    141 stdout closed early (a pipe reader gone): no message (the CLI, not an exception)
    143 terminated (SIGTERM): worker processes are shut down first (`TerminatedError`)
"""

from __future__ import annotations

import re


class MavplanError(Exception):
    """Base of every error mavplan raises on purpose.

    The message is in the library's own terms: a value a caller passed is named as the parameter it
    came in (``runs must be 1..10000000, got 0``), and ``terms`` lists those names, so that a front end
    can name them its own way (`in_terms`: the CLI's ``--runs``).
    """

    exit_code = 1

    def __init__(self, *args: object, terms: tuple[str, ...] = ()) -> None:
        super().__init__(*args)
        self.terms = tuple(terms)

    def in_terms(self, name_of) -> str:
        """The message with the first mention of each of `terms` given as ``name_of(term)``."""
        return named_in_terms(str(self), self.terms, name_of)


def named_in_terms(text: str, terms: tuple[str, ...], name_of) -> str:
    """`text` with the first whole-word mention of each of `terms` replaced by ``name_of(term)``."""
    for term in terms:
        text = re.sub(rf"(?<![\w-]){re.escape(term)}(?![\w-])", lambda _m, t=term: name_of(t), text, count=1)
    return text


class ScenarioError(MavplanError):
    """A scenario file (or a command-line value) is invalid.

    The message names the file and the key: ``missions/x.yaml:
    towers[2].range_m must be > 0, got -5``.
    """

    exit_code = 2


class UsageError(MavplanError):
    """The command line asks for something that cannot be done."""

    exit_code = 2


class MissionFormatError(MavplanError):
    """A mission file is malformed; the message names file and line."""

    exit_code = 3


class ParameterFileError(MavplanError):
    """A vehicle parameter file (or a mission's assumptions file) is malformed; the message names file and line."""

    exit_code = 3


class InfeasibleError(MavplanError):
    """No path meets the covariance bound."""

    exit_code = 4


class FileError(MavplanError):
    """A file could not be read or written."""

    exit_code = 5


class ClusterError(MavplanError):
    """The worker pool or the Dask cluster lost tasks or did not finish them in time."""

    exit_code = 6


class LinkError(MavplanError):
    """Base of the MAVLink link errors."""

    exit_code = 11


class NoHeartbeatError(LinkError):
    """No HEARTBEAT from a vehicle within the timeout."""

    exit_code = 10


class LinkOpenError(NoHeartbeatError):
    """The link itself could not be opened (port in use, no such device)."""


class TransferTimeoutError(LinkError):
    """The vehicle stopped answering in the middle of a transfer."""

    exit_code = 11


class UploadPartialError(TransferTimeoutError):
    """An upload timed out after some items were sent: the vehicle may hold a mix."""


class MissionRejectedError(LinkError):
    """The vehicle answered MISSION_ACK with an error result."""

    exit_code = 12


class UploadRejectedPartialError(MissionRejectedError):
    """The vehicle rejected an upload after some items were sent: it may hold a mix."""


class ReadbackMismatchError(LinkError):
    """The mission read back from the vehicle differs from the one sent."""

    exit_code = 13


class VerificationError(MavplanError):
    """A flight (live or Monte Carlo) broke what the plan promised."""

    exit_code = 14


class CommandRefusedError(LinkError):
    """The vehicle answered a COMMAND_LONG with a COMMAND_ACK other than ACCEPTED."""

    exit_code = 15


class FlightTimeoutError(LinkError):
    """The flight did not end within its time limit (the vehicle is still flying)."""

    exit_code = 16


class VehicleSetupError(LinkError):
    """The vehicle is not set up for what was asked (nothing was sent that would change it)."""

    exit_code = 17


class NotASimulatorError(VehicleSetupError):
    """Simulated fixes were asked for a vehicle that does not report a simulator's truth."""


class PreflightError(VehicleSetupError):
    """The vehicle would fly the mission differently from its plan: every mismatch is listed; nothing was sent."""


class StubKeyError(ValueError):
    """The SITL stub's signing key file is malformed (the stub exits 2 with its message)."""


class NonFiniteCovarianceError(ScenarioError):
    """The model's covariance went NaN or infinite (inputs beyond its numeric range).

    The scenario's bounds keep every input physical, so this is reached only
    with hand-made `ModelParams`; a rollout in that state is never feasible
    and a trajectory is refused rather than carrying NaN into a verdict.
    """


class PlanWarning(UserWarning):
    """A plan was made, but something in it will not do what the scenario asks (e.g. a final loiter's circle
    outside the goal ball).  The CLI prints it as one ``mavplan: warning: ...`` line on stderr."""


class MissionFileWarning(UserWarning):
    """A mission file was read, but not as written (e.g. its seq column was renumbered).

    The CLI prints it as one ``mavplan: warning: ...`` line on stderr; ``terms`` as `MavplanError`'s.
    """

    def __init__(self, *args: object, terms: tuple[str, ...] = ()) -> None:
        super().__init__(*args)
        self.terms = tuple(terms)

    def in_terms(self, name_of) -> str:
        return named_in_terms(str(self), self.terms, name_of)


class TerminatedError(BaseException):
    """SIGTERM reached the CLI: raised in the main thread so that every ``with`` block
    (the worker pool, open links, temp files) cleans up; the CLI exits 143.

    A BaseException, like KeyboardInterrupt: no ``except Exception`` swallows it.
    """

    exit_code = 143
