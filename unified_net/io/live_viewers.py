"""infer's live viewers: rerun's own streaming (--rerun-serve, --rerun-spawn) and the Foxglove
SDK's WebSocket server (--foxglove), writers beside the files.

In: infer's arguments. Out: writers (log(source, frame, timings_ms)) entered on the command's
ExitStack, so that they close with the files; the address a viewer connects to is printed
once the server listens.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from contextlib import ExitStack

from unified_net.core.field import FieldSpec

RERUN_PORT = 9876


def port_number(text: str, allow_any: bool = False) -> int:
    """argparse type: text -> a TCP port 1..65535 (0 too with allow_any: any free port)."""
    low = 0 if allow_any else 1
    if not text.isdigit() or not low <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number {low}..65535, got {text!r}")
    return int(text)


def add_viewer_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rerun-serve", type=port_number, nargs="?", const=RERUN_PORT, default=None, metavar="PORT",
                   help=f"serve the recording live over gRPC (default port {RERUN_PORT}): `rerun rerun+http://HOST:PORT/proxy` connects while frames arrive")
    p.add_argument("--rerun-spawn", action="store_true", help="start a rerun viewer on this machine and stream the recording to it live")
    p.add_argument("--foxglove", type=lambda t: port_number(t, allow_any=True), default=None, metavar="PORT",
                   help="serve the results live to Foxglove (WebSocket, ws://HOST:PORT; 0: any free port): image, annotations, field scene")
    p.add_argument("--viewer-host", default="0.0.0.0", metavar="IP", help="address the live viewer servers listen on (default 0.0.0.0: every interface)")


def viewer_writers(args: argparse.Namespace, stack: ExitStack, topics: Sequence[str], field: FieldSpec | None = None) -> list:
    """The live viewers infer's flags ask for, started and entered on `stack` -> their writers."""
    writers: list = []
    if args.rerun_serve is not None or args.rerun_spawn:
        import unified_net.io.rerun_quiet  # noqa: F401  (before rerun: see the module)

        # isort: split
        import rerun as rr

        from unified_net.io.rerun_log import RerunLogger

        sinks = []
        if args.rerun_serve is not None:
            sinks.append(rr.GrpcServerSink(args.viewer_host, args.rerun_serve))
        if args.rerun_spawn:
            port = RERUN_PORT + 1 if args.rerun_serve == RERUN_PORT else RERUN_PORT
            rr.spawn(port=port, connect=False)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
        writers.append(stack.enter_context(RerunLogger(None, topics, field=field, sinks=sinks)))
        if args.rerun_serve is not None:
            print(f"rerun: serving live at {sinks[0].uri} (connect with: rerun {sinks[0].uri.replace('0.0.0.0', '127.0.0.1')})", file=sys.stderr, flush=True)
    if args.foxglove is not None:
        from unified_net.io.foxglove_live import FoxgloveLive

        fox = stack.enter_context(FoxgloveLive(args.foxglove, host=args.viewer_host, field=field, topics=topics))
        host = "127.0.0.1" if args.viewer_host == "0.0.0.0" else args.viewer_host
        print(f"foxglove: serving live at ws://{host}:{fox.port} (Foxglove: Open connection -> Foxglove WebSocket)", file=sys.stderr, flush=True)
        writers.append(fox)
    return writers
