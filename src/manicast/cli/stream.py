"""``manicast stream --source FILE``: play a recording as a live NatNet (OptiTrack) stream.

A stand-in for Motive: start it first, then the client (``manicast run``, or any NatNet client)
pointed at ``--host``/``--port``. Every person of the episode is one marker set (named after the
person, the episode's markers in order, metres, z up); frames go at the recording's rate (or
``--rate-hz``) to each unicast client that pinged, and to ``--multicast GROUP`` when given. By
default the first frame waits for the first client; the stream ends after the recording (or runs
on with ``--loop``), after ``--duration`` seconds, or on Ctrl-C.

``--as skeleton`` streams each person as a Motive Skeleton asset instead (the 13 bones of the
Conventional Upper Body template, named ``<person>_<bone>``, posed from the recorded joints as
:func:`manicast.runtime.natnet_skeleton.bone_poses` states; ``--skeleton-coordinates local`` sends
them relative to their parent bones, as Motive's local setting does).

The recording is read as every command reads motion data (:mod:`manicast.cli.data_options`): a
C3D file or a Motive CSV export with a lab's own labels takes ``--joint-map FILE|PRESET`` (the
JSON map or preset of ``manicast data info``), a BVH file ``--length-unit`` / ``--up-axis``
(the *source's* up axis, for reading it: the stream itself is always z up).
"""

from __future__ import annotations

import argparse
import gc
import time
from pathlib import Path

from manicast.cli.data_options import add_read_options, read_options
from manicast.data.io import FORMATS, read_episodes
from manicast.runtime.natnet_packets import SUPPORTED_VERSIONS
from manicast.runtime.natnet_server import NatNetServer, StreamConfig

_VERSIONS = [f"{a}.{b}" for a, b in SUPPORTED_VERSIONS]


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add the top-level ``stream`` command."""
    parser = groups[""].add_parser(
        "stream", help="play a recording as a live NatNet stream", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--source", type=Path, required=True, help="a motion file or directory (any format)")
    parser.add_argument(
        "--episode", default=None, help="episode name when the source holds several (default: first)"
    )
    parser.add_argument("--format", choices=sorted(FORMATS), help="force the format (default: detect)")
    parser.add_argument("--host", default="127.0.0.1", help="address the command port binds to")
    parser.add_argument("--port", type=int, default=1510, help="command port (Motive: 1510)")
    parser.add_argument("--data-port", type=int, default=1511, help="multicast data port (Motive: 1511)")
    parser.add_argument(
        "--no-unicast", action="store_true", help="with --multicast: send frames by multicast only"
    )
    parser.add_argument("--multicast", metavar="GROUP", default=None, help="also send frames to this group")
    parser.add_argument(
        "--rate-hz", type=float, default=None, help="frames per second (default: the recording's)"
    )
    parser.add_argument("--natnet-version", choices=_VERSIONS, default="4.1", help="protocol version spoken")
    parser.add_argument("--loop", action="store_true", help="start again after the last frame")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    parser.add_argument("--no-wait", action="store_true", help="stream at once, without waiting for a client")
    parser.add_argument(
        "--as",
        dest="content",
        choices=("markers", "skeleton"),
        default="markers",
        help="a marker set per person (default) or a Motive skeleton per person",
    )
    parser.add_argument(
        "--skeleton-coordinates",
        choices=("global", "local"),
        default="global",
        help="with --as skeleton: bone poses in world (default) or parent-bone coordinates",
    )
    add_read_options(parser)
    parser.set_defaults(handler=run_stream)


def run_stream(args: argparse.Namespace) -> int:
    """Handler of ``stream``."""
    episodes = read_episodes(args.source, format=args.format, **read_options(args))
    if args.episode is None:
        episode = episodes[0]
    else:
        named = [ep for ep in episodes if ep.name == args.episode]
        if not named:
            raise ValueError(
                f"{args.source}: no episode named {args.episode!r} (have {[ep.name for ep in episodes][:10]})"
            )
        episode = named[0]
    major, minor = (int(p) for p in args.natnet_version.split("."))
    config = StreamConfig(
        host=args.host,
        command_port=args.port,
        data_port=args.data_port,
        multicast_group=args.multicast,
        unicast=not args.no_unicast,
        rate_hz=args.rate_hz,
        version=(major, minor),
        loop=args.loop,
        wait_for_client=not args.no_wait,
        content=args.content,
        skeleton_coordinates=args.skeleton_coordinates,
    )
    try:
        server = NatNetServer(episode, config)
    except OSError as err:  # port taken, address not on this machine
        raise ValueError(
            f"--host {args.host} --port {args.port}: cannot open the NatNet sockets ({err})"
        ) from err
    print(
        f"streaming {episode.name or args.source}: {len(episode.persons)} persons "
        + ("as skeletons " if args.content == "skeleton" else "")
        + f"({', '.join(episode.persons)}), {server.num_stream_frames} frames at {server.rate_hz:g} Hz, "
        f"NatNet {major}.{minor} on {args.host}:{server.port}"
        + (f", multicast {args.multicast}:{args.data_port}" if args.multicast else "")
        + ("" if args.no_wait else "; waiting for a client"),
        flush=True,
    )
    # This process only streams: freeze what exists now, so that a full garbage collection of it
    # (89-96 ms for the imports' objects, measured in bench runtime's stream child) never stalls
    # the stream past a client's stale-mocap limit (50 ms by default).
    gc.collect()
    gc.freeze()
    start = time.monotonic()
    with server:
        try:
            while not server.wait(0.2):
                if args.duration is not None and time.monotonic() - start >= args.duration:
                    break
        except KeyboardInterrupt:
            pass
    print(
        f"sent {server.frames_sent} frames to {len(server.clients())} unicast clients "
        f"({server.bad_requests} malformed requests ignored)",
        flush=True,
    )
    return 0
