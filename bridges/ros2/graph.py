"""The link's wait for the robot on the ROS graph, and the QoS check before the run."""

from __future__ import annotations

import time
from typing import Any

from wmr_hil.exceptions import LinkInitializationError

from .node import qos_mismatch


class GraphWait:
    """Mixed into :class:`~.link.Ros2Link` (``self.cfg``, ``self.rn``, the writers)."""

    def _endpoints(self) -> list[tuple[str, str, Any, Any]]:
        """(what, topic, our QoS spec, the graph query) of every endpoint we need."""
        cfg, n = self.cfg, self.rn.node
        out = [("subscriber", cfg.topic("commands"), cfg.qos["commands"], n.get_subscriptions_info_by_topic),
               ("publisher", cfg.topic("joint_states"), cfg.qos["joint_states"], n.get_publishers_info_by_topic)]
        if cfg.pose == "odometry":
            out.append(("publisher", cfg.topic("odometry"), cfg.qos["odometry"], n.get_publishers_info_by_topic))
        if self.time_mode == "lockstep":
            out.append(("subscriber", cfg.topic("clock"), cfg.qos["clock"], n.get_subscriptions_info_by_topic))
        return out

    def _wait_graph(self) -> None:
        """Until every topic has its peer (the robot's endpoints discovered), then the QoS
        of each against ours: a mismatch is refused here, naming the topic and policy."""
        deadline = time.monotonic() + self.cfg.connect_timeout_s
        eps = self._endpoints()
        while True:
            missing = [f"{topic} (no {what})" for what, topic, _, q in eps if not q(topic)]
            # and our writers matched to the robot's readers (what a publish reaches)
            missing += [f"{p.topic_name} (writer not matched)" for p in self._writers()
                        if p.get_subscription_count() == 0 and not missing]
            if not missing:
                break
            self._robot_gone()
            if time.monotonic() > deadline:
                raise LinkInitializationError(
                    f"ros2: within {self.cfg.connect_timeout_s} s (domain {self.cfg.domain_id}) "
                    f"the robot did not appear on: {', '.join(missing)}")
            self.rn.spin_once(0.05)
        problems = []
        for what, topic, spec, q in eps:
            for info in q(topic):
                for why in qos_mismatch(spec, info.qos_profile, we_subscribe=what == "publisher"):
                    node = info.node_name if not info.node_name.startswith("_") else "?"
                    problems.append(f"{topic}: {why} (node {node}; "
                                    f"ros2.qos.{self._kind_of(topic)} in the link config)")
        if problems:
            raise LinkInitializationError("ros2: QoS that cannot match:\n  " + "\n  ".join(problems))

    def _writers(self) -> list[Any]:
        return [p for p in (self._pub_cmd, self._pub_clock) if p is not None]

    def _kind_of(self, topic: str) -> str:
        for k in ("commands", "joint_states", "odometry", "clock"):
            if self.cfg.topic(k) == topic:
                return k
        return "?"

