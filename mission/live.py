"""What a running mission shows and hears: recording, ground station, web page.

:class:`LiveOutputs` gathers the outputs of one ``diverid run`` — the MCAP
recording (:mod:`mission.recording`, always; with ``--foxglove`` also
served live), the operator's MAVLink link (:mod:`mission.operator`,
``--operator URL``) and the web page (:mod:`mission.web`, ``--web``) — and
attaches them to the engine: each is a log listener and is called after
every tick, on the engine's thread.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from perception.errors import InputError


def parse_address(text: str, flag: str, default_host: str = "0.0.0.0") -> tuple[str, int]:
    """``[HOST]:PORT`` or ``PORT`` → ``(host, port)`` (:func:`drivers.webpage.parse_address`).

    Raises:
        InputError: naming ``flag``.
    """
    from drivers.webpage import parse_address as parse

    try:
        return parse(text, default_host)
    except ValueError as exc:
        raise InputError(str(exc), flag) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``diverid run`` for these outputs."""
    parser.add_argument("--mcap", metavar="FILE",
                        help="the MCAP recording (Foxglove schemas); default: beside the log, "
                             "same name, .mcap")
    parser.add_argument("--foxglove", metavar="[HOST:]PORT",
                        help="also serve the recording's channels live to Foxglove (WebSocket), "
                             "e.g. :8765")
    parser.add_argument("--operator", metavar="URL",
                        help="MAVLink link to the ground station, as the vehicle's onboard "
                             "computer (component 191): operator commands in, STATUSTEXT and "
                             "NAMED_VALUE_FLOAT out, e.g. udpout:192.168.2.1:14551")
    parser.add_argument("--operator-system", metavar="ID", type=int, default=1,
                        help="system id of the onboard-computer component: the vehicle's "
                             "(default: 1)")
    parser.add_argument("--web", metavar="[HOST:]PORT",
                        help="serve the live mission page, e.g. :8080 (every interface) or "
                             "127.0.0.1:8080")


class LiveOutputs:
    """The recording, the operator link and the web page of one mission run.

    Args:
        args: ``diverid run``'s arguments (:func:`add_arguments`).
        spec: the mission.
        log_path: the JSON Lines log (the recording goes beside it by default).

    Raises:
        InputError: a bad address or link, or a recording that cannot be created.
    """

    def __init__(self, args: argparse.Namespace, spec, log_path: Path):
        from .recording import MissionRecorder, default_path

        self.spec = spec
        self.recorder = None
        self.link = None
        self.web = None
        self.desk = None
        self.engine = None
        foxglove = parse_address(args.foxglove, "--foxglove", "127.0.0.1") \
            if getattr(args, "foxglove", None) else None
        self._web_address = parse_address(args.web, "--web") if getattr(args, "web", None) \
            else None
        self._operator = getattr(args, "operator", None)
        self._operator_system = getattr(args, "operator_system", 1)
        if not 1 <= self._operator_system <= 255:
            raise InputError(f"must be a MAVLink system id in 1..255, got {self._operator_system}",
                             "--operator-system")
        mcap = Path(args.mcap) if getattr(args, "mcap", None) else default_path(log_path)
        try:
            self.recorder = MissionRecorder(mcap, foxglove=foxglove)
        except OSError as exc:
            raise InputError(f"cannot be created ({exc}); expected a writable place for the "
                             "MCAP recording", str(mcap)) from None
        except RuntimeError as exc:  # the Foxglove server could not bind
            raise InputError(f"found {args.foxglove!r} that cannot be served ({exc})",
                             "--foxglove") from None
        self.mcap_path = mcap

    @property
    def frame_sinks(self) -> list:
        """Where annotated camera frames go (``write(image, index)``)."""
        sinks = [self.recorder]
        if self.web is not None:
            sinks.append(self.web)
        return sinks

    def attach(self, engine, clock) -> None:
        """Listen to the engine's log and open the link and the page.

        Raises:
            InputError: the operator link or the web address cannot be opened.
        """
        from .operator import OperatorDesk, OperatorLink

        self.engine = engine
        self.desk = OperatorDesk(engine)
        engine.add_listener(self.recorder.on_record)
        if self._operator:
            try:
                self.link = OperatorLink(self._operator, self.desk, clock,
                                         system_id=self._operator_system)
            except ValueError as exc:
                raise InputError(str(exc), "--operator") from None
            engine.add_listener(self._on_record_link)
        if self._web_address is not None:
            from .web import MissionPage

            self.web = MissionPage(self.spec, self.desk, *self._web_address)
            engine.add_listener(self.web.on_record)
            self.web.start()
            print(f"diverid: the live mission page is at {self.web.url}", flush=True)

    def _on_record_link(self, record: dict) -> None:
        if self.link is not None:
            if record.get("event") == "start":
                self.link.on_record(record)
                self.link.announce_targets()
                return
            self.link.on_record(record)

    def on_tick(self, ctx) -> None:
        """After each engine tick (engine thread): commands first, then the outputs."""
        if self.desk is not None:
            self.desk.service()
        if self.link is not None:
            self.link.on_tick(ctx)
        self.recorder.on_tick(ctx)
        if self.web is not None:
            self.web.on_tick(ctx, paused=self.engine.paused if self.engine else False)

    def write(self, image, index=None) -> None:
        for sink in self.frame_sinks:
            sink.write(image, index)

    def close(self) -> None:
        """Finish the recording, close the link and stop the page (also after a failure)."""
        errors = []
        for part in (self.web, self.link, self.recorder):
            if part is None:
                continue
            try:
                part.close()
            except Exception as exc:  # noqa: BLE001 - close the rest, then say
                errors.append(exc)
        if errors:
            raise errors[0]
