"""The rack: N simulated drive nodes and one MuJoCo plant on one bus connection.

One bus connection for all nodes (python-can's virtual bus copies every frame to every other
bus object, so one per node would cost N-fold), with frames dispatched by COB-ID through a
routing table rebuilt whenever a node's PDO configuration changes. Nodes that are not joints
(``sensors:``, a wrist force/torque sensor) take every frame but SYNC and filter for
themselves; what the rack uses of them is ``rack_nodes.RackNode``.

Time: the rack runs in lockstep with the bus's SYNC. On each SYNC every node applies its latched
RPDOs and sends its synchronous TPDOs (sampled at the SYNC), then the plant and the nodes'
servos advance by one SYNC period at the servo rate. While no SYNC comes (before the first, or
``sync_timeout_periods`` after the last) the rack free-runs at the servo rate on the clock it is
given, so brakes, heartbeats and timeouts still progress; a node with SYNC monitoring on
(0x1006) then faults, as a real drive does when its master stops.

The clock is a function returning microseconds: the in-process channel's virtual time for the
embedded default, ``time.monotonic`` for real time (``hal-sim``).

CAN controllers (issue 10): a real rack has a CAN controller per node, each with its own error
counters. On the in-process bus the rack declares one per node (``use_controllers``, keyed by
node id) and sends each node's frames through its own (``send_from``): an error on a node's
frame counts against its transmit counter, and every other node on the wire counts a receive
error. The bus reports each controller's state changes; the rack hands them to the node
(``can_state_changed``: its EMCYs, its 0x6007 reaction) and, while it is bus-off, neither gives
the node any frame (SYNC included) nor lets it send (a heartbeat or TPDO would be stale by the
time the bus is back). On any other python-can bus the rack sends through the connection's
one controller.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import can

from firmware_model.cia402 import Command
from firmware_model.node import ServoNode
from sim_bridge.config import RackConfig
from sim_bridge.inproc_bus import InProcessBus, VirtualCanChannel
from sim_bridge.plant import JointSpec, MujocoPlant
from sim_bridge.rack_nodes import RackNode, SensorFactory, joint_node, sensor_nodes

logger = logging.getLogger(__name__)

Clock = Callable[[], int]


class Rack:
    """The drives (``nodes``, one per joint) and the non-joint nodes (``sensors``, built by
    ``sensor_factory``, default ``rack_nodes.default_sensor_node``) on one plant."""

    def __init__(self, config: RackConfig, bus: can.BusABC, clock: Clock,
                 sensor_factory: SensorFactory | None = None) -> None:
        self.config = config
        self.bus = bus
        self.clock = clock
        self.servo_us = config.servo_period_us
        specs = []
        for jc in config.joints:
            specs.append(JointSpec(jc.name, 1.0, jc.brake.holding, jc.initial_position))
        self.plant = MujocoPlant(config.model, specs, obstacles=config.obstacles,
                                 objects=config.objects)
        # ---- per-node CAN controllers (in-process bus; module docstring) ----
        self._deaf: set[int] = set()  # nodes whose controller is bus-off
        # Frames lost at a node's receiver (fault injection: sim_bridge.fault_campaign): node
        # id -> a draw, called once per frame that would reach the node, True when it is lost.
        self.receive_faults: dict[int, Callable[[], bool]] = {}
        self.bus_off_discarded = 0  # frames a node sent while its controller was bus-off
        self._per_node = False
        if isinstance(bus, InProcessBus):
            self._per_node = True
            bus.use_controllers([jc.node_id for jc in config.joints]
                                + [sc.node_id for sc in config.sensors], self._can_state)
        self.nodes: list[ServoNode] = [
            joint_node(config, self.plant, i, self._transmitter(jc.node_id))
            for i, jc in enumerate(config.joints)]
        self.sensors: list[RackNode] = sensor_nodes(config, self.plant, self._transmitter,
                                                    sensor_factory)
        self._by_id = {n.id: n for n in self.nodes}
        self._routes: dict[int, list[ServoNode]] = {}
        self._route_key = -1
        self.time_us = clock()
        self.last_sync_us: int | None = None
        self.syncs = 0
        self.free_running = True
        self.frames_in = 0
        self._state_log: dict[int, tuple] = {}
        self.on_state_change: Callable[[ServoNode, str], None] | None = None
        # every frame received and sent (stamped when sent), as a real bus's candump would
        # see them where the rack's socket does not get its own frames back (hal-sim's log)
        self.taps: list[Callable[[can.Message], None]] = []

    # ---- bus side ---------------------------------------------------------------------------
    def _transmitter(self, node_id: int) -> Callable[[int, bytes], None]:
        """What node ``node_id`` sends through: its own controller on the in-process bus."""
        if not self._per_node:
            return self._transmit

        def transmit(can_id: int, data: bytes) -> None:
            if node_id in self._deaf:
                self.bus_off_discarded += 1
                return
            self._transmit(can_id, data, node_id)

        return transmit

    def _can_state(self, node_id: int, state: can.BusState) -> None:
        """The bus: node ``node_id``'s CAN controller changed error state."""
        if state is can.BusState.ERROR:
            self._deaf.add(node_id)
        else:
            self._deaf.discard(node_id)
        node = self._by_id.get(node_id)
        if node is not None:
            node.can_state_changed(state)
        for s in self.sensors:
            if s.node_id == node_id:
                s.can_state_changed(state)
        self._report_states()

    def _hearing(self) -> list[ServoNode]:
        """The nodes that receive: all but those whose controller is bus-off."""
        if not self._deaf:
            return self.nodes
        return [n for n in self.nodes if n.id not in self._deaf]

    def _reaches(self, node_id: int) -> bool:
        """Whether the frame now arriving gets past node ``node_id``'s receiver: neither
        bus-off nor lost there by an injected fault."""
        if node_id in self._deaf:
            return False
        lost = self.receive_faults.get(node_id)
        return lost is None or not lost()

    def _transmit(self, can_id: int, data: bytes, node_id: int | None = None) -> None:
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        try:
            if node_id is None:
                self.bus.send(msg)
            else:
                self.bus.send_from(node_id, msg)  # type: ignore[attr-defined]
            if self.taps:
                msg.timestamp = time.time()
                for tap in self.taps:
                    tap(msg)
        except can.CanError as exc:  # a lost frame, as on a real controller; said once
            self.send_errors += 1
            if self.send_errors == 1 or self.send_errors % 1000 == 0:
                logger.warning("send 0x%03X failed (%d so far): %s", can_id, self.send_errors,
                               exc)

    send_errors = 0

    def power_on(self) -> None:
        self.time_us = self.started_us = self.clock()  # start the rack's time now
        for node in self.nodes:
            node.now_us = self.time_us
            node.power_on()
        for sensor in self.sensors:
            sensor.now_us = self.time_us
            sensor.power_on()
        self._run_ticks(1)  # self-test done: every drive leaves Not ready to switch on by itself

    started_us = 0
    dropped_ticks = 0
    max_lag_us = 100_000  # further behind than this: skip ahead instead of racing

    def _routing(self) -> dict[int, list[ServoNode]]:
        """COB-ID -> the nodes that take it, rebuilt when a node's PDO configuration changed."""
        key = 0
        for n in self.nodes:
            pdo = n.pdo
            if pdo._dirty:
                pdo.compile()
            key += pdo.version  # versions only grow: the sum tells
        if key != self._route_key:
            routes: dict[int, list[ServoNode]] = {}
            for n in self.nodes:
                n.pdo.compile()
                for cob in (0x600 + n.id, *n.pdo.rx_by_cob):
                    routes.setdefault(cob, []).append(n)
            self._routes = routes
            self._route_key = key
        return self._routes

    def on_message(self, msg: can.Message) -> None:
        """Every frame the rack's bus connection receives."""
        for tap in self.taps:
            tap(msg)
        if msg.is_error_frame or msg.is_extended_id:
            return
        self.frames_in += 1
        can_id = msg.arbitration_id
        data = bytes(msg.data)
        remote = msg.is_remote_frame
        if can_id == self.nodes[0].sync_cob_id and not remote and len(data) <= 1:
            self._sync(data)
            return
        # Before the first SYNC (or once it is lost) time still has to move for every frame;
        # SYNC-locked, it does not: after this process was starved, the frames queued behind
        # this one may be the very SYNCs that prove the master alive.
        if self.last_sync_us is None or self.free_running:
            self.poll()
        faults = self.receive_faults
        if can_id == 0x000 or 0x701 <= can_id <= 0x77F or can_id in [
                n.sync_cob_id for n in self.nodes]:  # (a list: cheaper than a generator)
            for n in self._hearing():
                if not faults or self._reaches(n.id):
                    n.on_frame(can_id, data, remote)
        else:
            deaf = self._deaf
            for n in self._routing().get(can_id, ()):
                if (not deaf or n.id not in deaf) and (not faults or self._reaches(n.id)):
                    n.on_frame(can_id, data, remote)
        for s in self.sensors:  # every frame but SYNC: a sensor filters for itself
            if self._reaches(s.node_id):
                s.on_frame(can_id, data, remote)
        self._report_states()

    # ---- time -------------------------------------------------------------------------------
    # A SYNC advances the plant by at most this much: 0x1006 (any UNSIGNED32 a master writes,
    # up to 71 minutes) must not set how much work one frame costs
    MAX_LOCKSTEP_US = 100_000

    def expected_sync_period_us(self) -> int:
        """The period the rack runs in lockstep with: node 1's 0x1006, else the config's,
        bounded by ``MAX_LOCKSTEP_US``."""
        p = self.nodes[0].sync_period_us
        return min(p if p else self.config.sync_period_us, self.MAX_LOCKSTEP_US)

    def _run_ticks(self, count: int, until_us: int | None = None) -> None:
        """``count`` servo periods (or as many as end by ``until_us``, asked before each): every
        node's tick, then the plant's step. The rack's hot loop: its lookups are made once."""
        nodes, sensors, step, servo_us = self.nodes, self.sensors, self.plant.step, self.servo_us
        dt = servo_us * 1e-6
        while count if until_us is None else self.time_us + servo_us <= until_us:
            count -= 1
            self.time_us += servo_us
            for n in nodes:
                n.tick()
            for s in sensors:
                s.tick()
            step(dt)

    def _skip_ahead(self, now_us: int, keep_us: int) -> None:
        """More than ``max_lag_us`` behind the clock (a stalled process): drop ticks until
        only ``keep_us`` are left to run, instead of replaying the stall at full speed."""
        lag = now_us - self.time_us
        if lag <= self.max_lag_us:
            return
        skipped = (lag - keep_us) // self.servo_us
        if not self.dropped_ticks:
            logger.warning("rack fell %.0f ms behind the clock: skipping ahead", lag / 1000)
        self.dropped_ticks += skipped
        self.time_us += skipped * self.servo_us

    def _catch_up(self, now_us: int) -> None:
        self._skip_ahead(now_us, self.max_lag_us)
        self._run_ticks(0, until_us=now_us)

    # ---- real time: frames before physics ----------------------------------------------------
    defer_ticks = False
    """Set by a real-time receive loop (``hal-sim`` on a real bus): a SYNC's servo ticks are
    owed, and the loop runs them (:meth:`run_owed_ticks`) while no frame waits, so no request
    waits behind a period of physics; the next SYNC first runs what is still owed (the drives'
    time moves one period per SYNC, as in lockstep). Off in virtual time (one log per run)."""
    owed_ticks = 0

    def run_owed_ticks(self, limit: int) -> int:
        """Run up to ``limit`` owed servo ticks; how many are still owed."""
        n = min(limit, self.owed_ticks)
        self._run_ticks(n)
        self.owed_ticks -= n
        if n:
            self._report_states()
        return self.owed_ticks

    def poll(self) -> None:
        """Free-run when SYNC is absent; call often (the rack's timer or receive loop)."""
        now = self.clock()
        period = self.expected_sync_period_us()
        if self.last_sync_us is not None and \
                now - self.last_sync_us <= period * self.config.sync_timeout_periods:
            # SYNC-locked: time moves on each SYNC. In virtual time also once the bus's time
            # has passed what the last SYNC ran ahead: plant time never lags bus time (a SYNC
            # late or missing still leaves heartbeats, brakes and timers running)
            if self._ticks_to_bus_time() and self.time_us + self.servo_us <= now:
                self._catch_up(now)
                self._report_states()
            return
        if not self.free_running:
            self.free_running = True
            logger.warning("SYNC lost: free-running at the servo rate")
        self._catch_up(now)
        self._report_states()

    def attach_virtual(self, channel: VirtualCanChannel) -> None:
        """Run on an in-process channel's virtual clock: free-run by timers while SYNC is
        absent, and set a watchdog after each SYNC instead of polling every servo period."""
        self._channel = channel
        self._arm_free_run()

    _channel: VirtualCanChannel | None = None
    _free_run_armed = False

    def _arm_free_run(self) -> None:
        ch = self._channel
        if ch is None or self._free_run_armed:
            return
        self._free_run_armed = True
        ch.call_at(self.next_poll_us() * 1000, self._free_run_tick)

    def sync_locked(self) -> bool:
        """Running on the master's SYNC (not before the first, not free-running after one was
        lost)."""
        return self.last_sync_us is not None and not self.free_running

    def next_poll_us(self, coarse_us: int = 0) -> int:
        """When ``poll`` next has work (rack time, us): the next servo tick while free-running
        (or ``coarse_us`` on, to run that many microseconds of ticks at once), else the moment
        SYNC counts as lost. A receive loop sleeps until then unless a frame comes: polling
        every servo period while SYNC-locked only burns system calls."""
        if self.last_sync_us is None or self.free_running:
            return self.time_us + max(self.servo_us, coarse_us)
        period = self.expected_sync_period_us()
        watchdog = self.last_sync_us + round(period * self.config.sync_timeout_periods) + 1
        if self._ticks_to_bus_time():  # also where the look-ahead runs out
            return min(watchdog, self.time_us + self.servo_us)
        return watchdog

    def _ticks_to_bus_time(self) -> bool:
        """Virtual time, ticks not deferred: while SYNC-locked, ``poll`` also ticks from the
        end of the last SYNC's look-ahead on to the bus's time."""
        return self._channel is not None and not self.defer_ticks

    def _free_run_tick(self) -> None:
        self._free_run_armed = False
        self.poll()
        self._arm_free_run()

    def _sync(self, data: bytes) -> None:
        if self.owed_ticks:  # the last SYNC's period first: ticks belong between SYNCs
            self.run_owed_ticks(self.owed_ticks)
        now = self.clock()
        if self.free_running or self.last_sync_us is None:
            self._catch_up(now)
            self.time_us = max(self.time_us, now - self.servo_us)
        else:  # SYNC-locked; if this process was starved, skip the whole stall
            self._skip_ahead(now, 0)
        self.free_running = False
        self.last_sync_us = now
        self.syncs += 1
        hearing = self._hearing()
        if self.receive_faults:  # a SYNC lost at a receiver is neither latched nor answered
            hearing = [n for n in hearing if self._reaches(n.id)]
        sensors = [s for s in self.sensors if self._reaches(s.node_id)]
        for n in hearing:
            n.sync_received()
        for s in sensors:
            s.sync_received()
        for n in hearing:
            n.transmit_sync_pdos()
        for s in sensors:
            s.transmit_sync_pdos()
        # Real time: exactly one SYNC period of servo ticks per SYNC, the drives' time moves
        # with the master's SYNC whatever the delay with which this process saw it. Virtual
        # time: up to one period past the SYNC's own time (at most the config's period; the
        # rack's timer ticks on from there to the bus's time), so that SYNCs closer together
        # than the period (a fuzzer's, a master's burst) cannot run the plant ahead of the bus,
        # and a long 0x1006 cannot leave a drive a long look-ahead behind the frames it gets
        period = self.expected_sync_period_us()
        if self._channel is not None:
            lead = min(period, self.config.sync_period_us)
            ticks = max(0, (now + lead - self.time_us) // self.servo_us)
        else:
            ticks = max(1, period // self.servo_us)
        if self.defer_ticks:
            self.owed_ticks += ticks
        else:
            self._run_ticks(ticks)
        self._report_states()
        if self._channel is not None and not self._free_run_armed:
            self._arm_free_run()

    def _report_states(self) -> None:
        if self.on_state_change is None:
            return
        for n in self.nodes:
            d = n.drive
            st = (n.nmt.state, d.sm.state, d.brake.is_closed, d.error_code)
            if self._state_log.get(n.id) != st:
                self._state_log[n.id] = st
                brake = "applied" if d.brake.is_closed else "open"
                self.on_state_change(n, f"NMT {n.nmt.state.name}, {d.sm.state.name}, "
                                        f"brake {brake}"
                                     + (f", error 0x{d.error_code:04X}" if d.error_code else ""))

    def close_brakes(self) -> None:
        """Leave safely: every drive disables voltage (holding while its brake closes)."""
        for n in self.nodes:
            n.drive.local_command(Command.DISABLE_VOLTAGE)
        self._run_ticks(max(n.drive.brake.engage_delay_us for n in self.nodes)
                        // self.servo_us + 5)
