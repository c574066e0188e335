"""One rclpy context, node and executor of wmr-hil's own (link, robot, telemetry sink).

Each user gets its own ``rclpy.Context`` (one DDS participant), so a link and a telemetry
sink in one process do not share a shutdown. QoS profiles come from the config's
:class:`~.config.QosSpec`; a QoS that cannot match is found two ways and reported, never
silent: before the run, by comparing with the QoS of the endpoints already on the topic
(:func:`qos_mismatch`), and during it, by the middleware's incompatible-QoS event.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

from wmr_hil.exceptions import LinkInitializationError

from . import env as ros_env
from .config import QosSpec


def qos_profile(spec: QosSpec):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
        reliability=(ReliabilityPolicy.RELIABLE if spec.reliability == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local"
                    else DurabilityPolicy.VOLATILE))


def _name(policy: Any) -> str:
    return getattr(policy, "name", str(policy)).lower()


def qos_mismatch(ours: QosSpec, theirs: Any, we_subscribe: bool) -> list[str]:
    """Why a reader and a writer of these QoS do not match (DDS request/offered rules:
    a reliable reader needs a reliable writer; a transient-local reader needs a
    transient-local writer); [] when they match. ``theirs``: an rclpy QoSProfile."""
    rel, dur = _name(theirs.reliability), _name(theirs.durability)
    out = []
    if we_subscribe:
        if ours.reliability == "reliable" and rel == "best_effort":
            out.append("reliability: the link asks reliable, the publisher offers best_effort")
        if ours.durability == "transient_local" and dur == "volatile":
            out.append("durability: the link asks transient_local, the publisher offers volatile")
    else:
        if rel == "reliable" and ours.reliability == "best_effort":
            out.append("reliability: the subscriber asks reliable, the link offers best_effort")
        if dur == "transient_local" and ours.durability == "volatile":
            out.append("durability: the subscriber asks transient_local, the link offers volatile")
    return out


class RosNode:
    """A context of its own, one node in it, a single-threaded executor."""

    def __init__(self, name: str, domain_id: int, environment: dict[str, str],
                 namespace: str = "", use_sim_time: bool = False):
        ros_env.apply(environment)
        rclpy = ros_env.import_rclpy()
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        self.rclpy = rclpy
        self.context = rclpy.Context()
        try:
            rclpy.init(context=self.context, domain_id=int(domain_id),
                       signal_handler_options=rclpy.SignalHandlerOptions.NO)
        except Exception as exc:
            raise LinkInitializationError(f"ros2: rclpy.init (domain {domain_id}) failed: {exc}") from exc
        params = [Parameter("use_sim_time", Parameter.Type.BOOL, True)] if use_sim_time else []
        self.node = rclpy.create_node(name, namespace=namespace or "", context=self.context,
                                      parameter_overrides=params)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.qos_events: list[str] = []
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._closed = False

    # QoS events -----------------------------------------------------------------------
    def _event(self, topic: str, role: str) -> Callable[[Any], None]:
        def cb(info: Any) -> None:
            kind = _name(getattr(info, "last_policy_kind", "?"))
            with self._lock:
                self.qos_events.append(f"{topic}: incompatible QoS ({role}): policy {kind}")
        return cb

    def subscription(self, msg_type: Any, topic: str, cb: Callable, spec: QosSpec):
        from rclpy.event_handler import SubscriptionEventCallbacks
        return self.node.create_subscription(
            msg_type, topic, cb, qos_profile(spec),
            event_callbacks=SubscriptionEventCallbacks(
                incompatible_qos=self._event(topic, "requested")))

    def publisher(self, msg_type: Any, topic: str, spec: QosSpec):
        from rclpy.event_handler import PublisherEventCallbacks
        return self.node.create_publisher(
            msg_type, topic, qos_profile(spec),
            event_callbacks=PublisherEventCallbacks(
                incompatible_qos=self._event(topic, "offered")))

    # spinning ---------------------------------------------------------------------------
    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def spin_in_thread(self) -> None:
        def run() -> None:
            ex = self.executor
            while not self._closed and self.context.ok():
                try:
                    ex.spin_once(timeout_sec=0.05)
                except Exception:  # the context shut down under us
                    if self._closed:
                        return
                    raise
        self._thread = threading.Thread(target=run, name="ros2-spin", daemon=True)
        self._thread.start()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:
            pass
        try:
            self.node.destroy_node()
        except Exception:
            pass
        try:
            if self.context.ok():
                self.rclpy.shutdown(context=self.context)
        except Exception:
            pass
