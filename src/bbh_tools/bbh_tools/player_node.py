"""bbh_player: play a recording back onto its ROS topics (stands in for ``ros2 bag play``).

The rosbag2 player is not available here (../shared/ENVIRONMENT.md).  This
node reads a bbh recording (or one plain rosbag2 bag directory, mcap or
sqlite3) with :func:`bbh_tools.bag.open_raw_messages` and republishes every
message as the serialised CDR it was recorded as (``Publisher.publish(bytes)``:
no conversion, byte for byte what the recorder received), on the recorded
topic names (``--ros-args -r old:=new`` remaps them), segment by segment in
timestamp order.

Recorded ``/clock`` is played back like any topic, so sim-time nodes fed by
the player (an estimator or controller run again on recorded hardware state,
RViz on the markers) follow the recorded time.

Parameters (node section ``bbh_player``):

``input``                 str    recording directory or rosbag2 bag directory (required)
``topics``                str[]  topics to play; empty (default) = every recorded topic
``rate``                  float  speed against the recorded time; 1 = as recorded,
                                 0 = as fast as DDS takes it (default 1)
``start_offset_s``        float  skip this much recorded time from the first message [s]
``wait_for_subscribers``  str[]  ``"/topic=count"``: start only once each played topic
                                 listed has that many DDS-matched subscribers
``startup_timeout_s``     float  wall time to wait for them [s] (default 30)
``startup_settle_s``      float  wall pause once they are matched [s] (default 0.5)
``qos_depth``             int    reliable keep-last depth of every publisher (default
                                 as the lock-step writers)

Before exiting, the player waits (up to ``ACK_TIMEOUT_S``) until every reader
has acknowledged what it was sent, then logs how many messages of which
topics it played.  A missing or corrupt recording, a topic it does not hold,
or a message type that cannot be imported is a start-up error naming it
(exit 2); corrupt data met during playback stops the playback with that
error (exit 2) after what was readable has been published.  SIGINT stops it
between messages.
"""
from __future__ import annotations

import sys
import time
from types import FrameType
from typing import Any, Iterator

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from bbh_core.params import ParamSpec, ParamsError
from bbh_tools.bag import BagError, open_raw_messages
from bbh_tools.node_support import (LOCKSTEP_DEPTH, LoopbackRequiredError, declare_tool_schema,
                                    fatal, lockstep_qos, require_localhost_discovery,
                                    stop_on_signals)
from bbh_tools.recorder_node import message_class

NODE_NAME = 'bbh_player'
ACK_TIMEOUT_S = 10.0        # wall-clock wait at exit for readers to acknowledge [s]
MAX_SLEEP_S = 0.05          # longest single sleep while pacing: bounds the SIGINT latency

PLAYER_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('input', 'str', 'recording directory (or rosbag2 bag directory) to play'),
    ParamSpec('topics', 'str[]', 'topics to play; empty = every recorded topic', default=[]),
    ParamSpec('rate', 'float', 'playback speed against the recorded time; 0 = as fast as '
              'possible', default=1.0, minimum=0.0),
    ParamSpec('start_offset_s', 'float', 'recorded time skipped from the first message [s]',
              default=0.0, minimum=0.0),
    ParamSpec('wait_for_subscribers', 'str[]', 'start only once each "topic=count" has that '
              'many DDS-matched subscribers (topics among those played)', default=[]),
    ParamSpec('startup_timeout_s', 'float', 'wall-clock wait for the subscribers [s]',
              default=30.0, minimum=0.0, exclusive_minimum=True),
    ParamSpec('startup_settle_s', 'float', 'wall-clock pause once they are matched [s]',
              default=0.5, minimum=0.0),
    ParamSpec('qos_depth', 'int', 'keep-last depth of each reliable publisher [messages]',
              default=LOCKSTEP_DEPTH, minimum=1),
)


class PlayerNode(Node):
    """Republish a recording's messages, raw, paced by their recorded timestamps."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        values = declare_tool_schema(self, PLAYER_SPECS)
        self.rate = values['rate']
        self.start_offset_ns = round(values['start_offset_s'] * 1e9)
        self.startup_timeout_s = values['startup_timeout_s']
        self.startup_settle_s = values['startup_settle_s']
        wanted = list(values['topics']) or None
        try:
            self.types, self._messages = open_raw_messages(values['input'], wanted)
        except BagError as exc:
            raise ParamsError('input', str(exc)) from None
        self.wait_for: list[tuple[str, int]] = []
        for entry in values['wait_for_subscribers']:
            topic, _, count = entry.partition('=')
            if topic not in self.types or not count.isdigit():
                raise ParamsError('wait_for_subscribers',
                                  f'{entry!r} is not "/topic=count" for a played topic '
                                  f'(playing: {", ".join(sorted(self.types))})')
            self.wait_for.append((topic, int(count)))
        qos = lockstep_qos(values['qos_depth'])
        self.publishers_by_topic: dict[str, Any] = {}
        for topic, msgtype in sorted(self.types.items()):
            self.publishers_by_topic[topic] = self.create_publisher(
                message_class(msgtype, 'input'), topic, qos)
        self.played: dict[str, int] = {t: 0 for t in self.types}
        self._stop_requested = False
        self.get_logger().info(f'playing {values["input"]} at rate {self.rate:g}: '
                               + ', '.join(f'{t} ({ty})' for t, ty in sorted(self.types.items())))

    def request_stop(self, signum: int | None = None, _frame: FrameType | None = None) -> None:
        """Signal handler: stop between messages."""
        self._stop_requested = True

    def wait_for_subscribers(self) -> None:
        """Block until every ``wait_for_subscribers`` entry is DDS-matched.

        :raises TimeoutError: naming what is missing after startup_timeout_s.
        """
        deadline = time.monotonic() + self.startup_timeout_s
        while True:
            missing = [f'{t} ({self.publishers_by_topic[t].get_subscription_count()}/{c})'
                       for t, c in self.wait_for
                       if self.publishers_by_topic[t].get_subscription_count() < c]
            if not missing:
                break
            if self._stop_requested:
                return
            if time.monotonic() > deadline:
                raise TimeoutError(f'no subscribers after {self.startup_timeout_s} s: '
                                   + ', '.join(missing))
            time.sleep(0.05)
        time.sleep(self.startup_settle_s)

    def play(self) -> int:
        """Publish every message, paced by ``rate``; returns the number published."""
        first_ns: int | None = None
        wall0 = 0.0
        publish = {t: p.publish for t, p in self.publishers_by_topic.items()}
        played = self.played
        messages: Iterator[tuple[int, str, bytes]] = self._messages
        n = 0
        for stamp_ns, topic, raw in messages:
            if self._stop_requested:
                break
            if first_ns is None:
                first_ns = stamp_ns
                wall0 = time.monotonic()
            if stamp_ns - first_ns < self.start_offset_ns:
                continue
            if self.rate > 0.0:
                target = wall0 + (stamp_ns - first_ns - self.start_offset_ns) * 1e-9 / self.rate
                while not self._stop_requested:
                    delay = target - time.monotonic()
                    if delay <= 0.0:
                        break
                    time.sleep(min(delay, MAX_SLEEP_S))
            publish[topic](raw)
            played[topic] += 1
            n += 1
        return n

    def wait_for_acks(self) -> None:
        for topic, pub in self.publishers_by_topic.items():
            if not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
                self.get_logger().warning(f'{topic}: not every reader acknowledged the last '
                                          f'messages within {ACK_TIMEOUT_S} s')


def main(args: list[str] | None = None) -> None:
    """Entry point of ``player_node``."""
    try:
        require_localhost_discovery()
    except LoopbackRequiredError as exc:
        fatal(str(exc))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: PlayerNode | None = None
    error: str | None = None
    try:
        node = PlayerNode()
        stop_on_signals(node.request_stop)
        node.wait_for_subscribers()
        t0 = time.monotonic()
        try:
            n = node.play()
        finally:
            node.wait_for_acks()
        node.get_logger().info(
            f'played {n} messages in {time.monotonic() - t0:.3f} s: '
            + ', '.join(f'{t} {c}' for t, c in sorted(node.played.items())))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParamsError, BagError, TimeoutError) as exc:
        error = str(exc)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if error is not None:
        fatal(error)
    sys.exit(0)


if __name__ == '__main__':
    main()
