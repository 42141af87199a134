//! The hil [`ControlPort`]: it sends the state over the link, waits for the answer by the
//! tick's deadline ([`Pacer`]), checks what it will apply ([`Limits`]) and watches the node
//! ([`FaultMonitor`]).

use crate::hil::limits::Limits;
use crate::hil::link_error;
use crate::hil::monitor::FaultMonitor;
use crate::hil::node::ChildGuard;
use crate::hil::options::{HilMode, HilOptions, OnFault};
use crate::hil::pacer::{instant_at, Pacer};
use crate::hil::stats::{rss_kib, Histogram, MemorySample, TargetCosts};
use controller::VesselState;
use plant_sim::stepping::{ControlPort, Exchange, TickTelemetry};
use plant_sim::stop::{signal_name, Stop};
use plant_sim::{PlantError, Scenario};
use shm_bridge::clock::monotonic_ns;
use shm_bridge::{
    CommandMsg, Peer, PlantLink, StateMsg, COMMAND_READY, COMMAND_REFUSED, COMMAND_STEP, STATE_RUN,
};
use std::time::{Duration, Instant};

/// `CommandMsg::status` of `StepStatus::QpFallback`, `StepStatus::BudgetExit` and
/// `StepStatus::InvalidMeasurement`.
const STATUS_BUDGET_EXIT: u32 = shm_bridge::messages::step_status_code(controller::StepStatus::BudgetExit);
const STATUS_QP_FALLBACK: u32 = shm_bridge::messages::step_status_code(controller::StepStatus::QpFallback);
const STATUS_INVALID_MEASUREMENT: u32 =
    shm_bridge::messages::step_status_code(controller::StepStatus::InvalidMeasurement);

/// The tick at which memory is first sampled (after warm-up).
pub const MEMORY_WARMUP_TICKS: usize = 1000;

/// Lockstep: the node's liveness is checked this often while waiting.
const LIVENESS_SLICE: Duration = Duration::from_millis(20);
/// Lockstep, while in a fault: how long a tick waits for a (restarted) node's answer
/// before the safe command.
const FAULT_WAIT: Duration = Duration::from_millis(100);

/// The hil [`ControlPort`]: the state over the link, the answer by the deadline, the fault
/// state machine, the figures of the link.
pub struct HilPort<'a, L: PlantLink> {
    pub(crate) link: L,
    pub(crate) opts: &'a HilOptions,
    pub(crate) ts: f64,
    pub(crate) run_id: u64,
    pub(crate) limits: Limits,
    pub(crate) child: ChildGuard,
    pub(crate) pacer: Pacer,
    pub monitor: FaultMonitor,
    pub(crate) round_trips: Histogram,
    pub(crate) memory: MemorySample,
    pub(crate) last: Option<CommandMsg>,
    /// The command the plant wants to apply this tick (the controller's, held, or safe)...
    pub(crate) applied: (f64, f64),
    /// ...and the one it applied last tick, which the rate limits count from.
    pub(crate) previous: (f64, f64),
    pub(crate) deadline_misses: usize,
    pub(crate) stale: usize,
    pub(crate) duplicates: usize,
    pub(crate) future: usize,
    pub(crate) foreign: usize,
    pub(crate) step_ns_sum: f64,
    pub(crate) answered: usize,
    pub(crate) precision_bits: u32,
    pub(crate) fallbacks: usize,
    pub(crate) budget_exits: usize,
    pub(crate) not_optimal: usize,
    pub(crate) waypoints_reached: usize,
    /// When the link was last asked about the node, and what it said.
    pub(crate) peer_checked: Option<(Instant, Peer)>,
    pub(crate) node_pids: Vec<u32>,
    /// Commands whose status says the node refused the measurement (or saw a time jump).
    pub(crate) refused: usize,
    /// The ticks of those commands.
    pub(crate) refused_ticks: Vec<usize>,
    pub(crate) target: TargetCosts,
    /// The plant killed the node and started it again (a `kill` fault) and no command of the
    /// new one has come yet: a lockstep tick in the fault waits for it up to the connect
    /// timeout, not [`FAULT_WAIT`], so that the new node's start-up (tens of milliseconds, more
    /// on a loaded machine) costs a fixed one tick of the safe command: the run stays
    /// deterministic.
    pub(crate) restarting: bool,
    /// The last state sent (a `duplicate` fault sends it again).
    pub(crate) last_state: Option<StateMsg>,
}

impl<'a, L: PlantLink> HilPort<'a, L> {
    /// The port of run `run_id` over `link` (`child`: the spawned node, if any).
    pub(crate) fn new(
        link: L,
        opts: &'a HilOptions,
        scenario: &Scenario,
        run_id: u64,
        child: ChildGuard,
    ) -> Self {
        HilPort {
            link,
            opts,
            ts: scenario.ts,
            run_id,
            limits: Limits::of(scenario),
            child,
            pacer: Pacer::new(Duration::from_secs_f64(scenario.ts / opts.rate_scale)),
            monitor: FaultMonitor::default(),
            round_trips: Histogram::default(),
            memory: MemorySample::default(),
            last: None,
            applied: (0.0, 0.0),
            previous: (0.0, 0.0),
            deadline_misses: 0,
            stale: 0,
            duplicates: 0,
            future: 0,
            foreign: 0,
            step_ns_sum: 0.0,
            answered: 0,
            precision_bits: 64,
            fallbacks: 0,
            budget_exits: 0,
            not_optimal: 0,
            waypoints_reached: 0,
            peer_checked: None,
            node_pids: Vec::new(),
            refused: 0,
            refused_ticks: Vec::new(),
            target: TargetCosts::default(),
            restarting: false,
            last_state: None,
        }
    }

    pub(crate) fn precision(&self) -> &'static str {
        if self.precision_bits == 32 {
            "f32"
        } else {
            "f64"
        }
    }

    /// Waits for the node's handshake (its READY for this run), offering the configuration
    /// meanwhile.
    pub(crate) fn connect(&mut self, stop: &dyn Stop) -> Result<(), PlantError> {
        let until = Instant::now() + self.opts.connect_timeout;
        // READYs of another run: the first one's run id and node pid, and how many.
        let mut other_ready: Option<(u64, u32, usize)> = None;
        loop {
            self.link.offer_config().map_err(link_error)?;
            let slice = (Instant::now() + Duration::from_millis(1)).min(until);
            if let Some(c) = self
                .link
                .recv_command(slice, &|| stop.requested().is_some())
                .map_err(link_error)?
            {
                if c.run_id == self.run_id
                    && c.kind == COMMAND_READY
                    && c.protocol != shm_bridge::messages::PROTOCOL
                {
                    return Err(PlantError::run(format!(
                        "the controller node (pid {}) speaks protocol {} and this plant {}: it is another build; rebuild both (cargo build --release, and for --link qemu cd controller/firmware && cargo build --release)",
                        c.node_pid,
                        c.protocol,
                        shm_bridge::messages::PROTOCOL
                    )));
                }
                if c.run_id == self.run_id && c.kind == COMMAND_READY {
                    self.precision_bits = c.precision_bits;
                    self.monitor.heard();
                    return Ok(());
                }
                if c.run_id == self.run_id && c.kind == COMMAND_REFUSED {
                    return Err(PlantError::run(format!(
                        "the controller node (pid {}, f{}) cannot build a controller from this run's configuration; its stderr says why",
                        c.node_pid, c.precision_bits
                    )));
                }
                if c.run_id != self.run_id {
                    self.foreign += 1;
                    if c.kind == COMMAND_READY {
                        // Counted and named at the timeout: a node is there, serving
                        // another run (was: ignored, and "no controller node connected").
                        other_ready.get_or_insert((c.run_id, c.node_pid, 0)).2 += 1;
                    }
                }
            }
            if let Some(sig) = stop.requested() {
                // Nothing ran: nothing of an earlier run in the output directory is touched.
                return Err(PlantError::signal(
                    sig,
                    format!(
                        "{} while waiting for the controller node: no run, nothing written",
                        signal_name(sig)
                    ),
                ));
            }
            if Instant::now() >= until || self.child.exited() {
                let other = other_ready.map_or(String::new(), |(id, pid, n)| {
                    let pid = if pid == 0 { String::new() } else { format!(", pid {pid}") };
                    format!(
                        "; a node of another run answered instead ({n} READY of run {id:016x}{pid}, this run is {:016x}): a node still serving an earlier plant's run?",
                        self.run_id
                    )
                });
                return Err(PlantError::run(format!(
                    "no controller node connected to {} within {:.1} s{other}",
                    self.link.name(),
                    self.opts.connect_timeout.as_secs_f64()
                )));
            }
        }
    }

    /// What is known of the node: a spawned child that exited is gone at once; the link's
    /// answer (a listing of iceoryx2's nodes, costly next to a 1 ms tick) is asked at most
    /// every [`LIVENESS_SLICE`] and remembered in between.
    fn peer(&mut self) -> Peer {
        if self.child.exited() {
            return Peer::Gone;
        }
        let fresh = self
            .peer_checked
            .is_some_and(|(at, _)| at.elapsed() < LIVENESS_SLICE);
        if !fresh {
            self.peer_checked = Some((Instant::now(), self.link.node()));
        }
        self.peer_checked.map_or(Peer::Unknown, |(_, p)| p)
    }
}

impl<L: PlantLink> ControlPort for HilPort<'_, L> {
    /// A `duplicate` fault: this tick's state sent again over the link, after its command.
    fn repeat_state(&mut self, _k: usize) -> Result<(), PlantError> {
        match self.last_state {
            Some(s) => self.link.send_state(&s).map_err(link_error),
            None => Ok(()),
        }
    }

    /// A `kill` fault: the node the plant started (a process on shared memory, QEMU behind a
    /// byte link) is killed (SIGKILL) and started again at once, as a supervisor would. The
    /// plant is not told: it finds the node gone on this tick's exchange like any dead node,
    /// applies the safe command (`--on-fault wait`, which [`HilOptions::check`] requires),
    /// offers the configuration, and the new node's first answer ends the fault. In-process
    /// the fresh controller answers this very tick.
    fn restart(&mut self, k: usize, t: f64) -> Result<(), PlantError> {
        if self.child.kill_and_respawn()? || self.link.restart_node().map_err(link_error)? {
            log::warn!(
                "plant: fault: the controller node killed at tick {k} (t = {t:.1} s) and started again"
            );
            // Liveness is asked afresh: the answer remembered is the killed node's.
            self.peer_checked = None;
            self.restarting = true;
            Ok(())
        } else {
            Err(PlantError::usage(
                "a node `kill` over a link needs a node the plant starts itself (plant test, plant hil --spawn-controller, or --link qemu)",
            ))
        }
    }

    fn exchange(
        &mut self,
        k: usize,
        t: f64,
        s: &VesselState<f64>,
        stop: &dyn Stop,
    ) -> Result<Exchange, PlantError> {
        let paced = self.opts.mode == HilMode::Paced;
        if paced {
            self.pacer.start_tick(k);
        }
        if self.monitor.in_fault() {
            // A restarted node needs the configuration: keep offering it.
            self.link.offer_config().map_err(link_error)?;
        }
        let sent_ns = monotonic_ns();
        let sent = Instant::now();
        let state = StateMsg {
            run_id: self.run_id,
            seq: k as u64,
            t,
            state: s.to_array(),
            sent_ns,
            status: STATE_RUN,
            _reserved: 0,
        };
        self.link.send_state(&state).map_err(link_error)?;
        self.last_state = Some(state);
        // Paced: the end of the tick. Lockstep: the fault timeout (shorter while in a fault,
        // where the tick only gives a restarted node the chance to answer).
        let (deadline_ns, deadline) = if paced {
            let d = self.pacer.deadline_ns(k);
            (d, instant_at(d))
        } else {
            let wait = if self.monitor.in_fault() && self.restarting {
                self.opts.connect_timeout
            } else if self.monitor.in_fault() {
                self.opts.deadline.min(FAULT_WAIT)
            } else {
                self.opts.deadline
            };
            (u64::MAX, sent + wait)
        };
        let stopped = || stop.requested().is_some();
        let mut reply: Option<CommandMsg> = None;
        let mut late = false;
        let mut peer = Peer::Unknown;
        loop {
            let until = if paced {
                deadline
            } else {
                deadline.min(Instant::now() + LIVENESS_SLICE)
            };
            match self.link.recv_command(until, &stopped).map_err(link_error)? {
                Some(c) if c.run_id != self.run_id => self.foreign += 1,
                Some(c) if c.kind == COMMAND_REFUSED => {
                    log::warn!(
                        "plant: a controller node (pid {}) cannot serve this run's configuration",
                        c.node_pid
                    );
                }
                Some(c) if c.kind == COMMAND_READY => {
                    self.monitor.heard();
                    self.precision_bits = c.precision_bits;
                    log::warn!(
                        "plant: a controller node (pid {}) joined the run at tick {k}",
                        c.node_pid
                    );
                    if self.restarting {
                        // The node the plant started again may have subscribed after this
                        // tick's state went out: it gets it again (a node that has it drops
                        // the repeat).
                        self.link.send_state(&state).map_err(link_error)?;
                    }
                }
                Some(c) if c.seq == k as u64 => {
                    self.round_trips.record(sent.elapsed().as_nanos() as u64);
                    reply = Some(c);
                    // Copies of it already queued are duplicates (later ones count as stale
                    // at the next tick).
                    let now = Instant::now();
                    while let Some(d) = self.link.recv_command(now, &stopped).map_err(link_error)? {
                        if d.run_id != self.run_id {
                            self.foreign += 1;
                        } else if d.kind != COMMAND_STEP {
                            // A (replacement) node's handshake: it is there.
                            self.monitor.heard();
                        } else if d.seq == k as u64 {
                            self.duplicates += 1;
                        } else {
                            self.stale += usize::from(d.seq < k as u64);
                            self.future += usize::from(d.seq > k as u64);
                        }
                    }
                    break;
                }
                Some(c) if c.seq < k as u64 => {
                    // A late answer (or a late copy of one): the node is alive, only slow.
                    self.stale += 1;
                    late = true;
                    self.monitor.heard();
                }
                Some(_) => self.future += 1,
                None => {
                    if stopped() {
                        return Ok(Exchange::default());
                    }
                    if self.restarting && self.monitor.in_fault() {
                        // The new node subscribes when it is up: the configuration is offered
                        // until it answers, not once a tick. The killed node is gone (the
                        // liveness check would end the tick at once): only the new one's
                        // death ends the wait early.
                        self.link.offer_config().map_err(link_error)?;
                        if Instant::now() >= deadline || self.child.exited() {
                            break;
                        }
                        continue;
                    }
                    if Instant::now() >= deadline {
                        break;
                    }
                    if !paced {
                        peer = self.peer();
                        if peer == Peer::Gone {
                            break;
                        }
                    }
                }
            }
        }
        // The command counts from the time the node sent it, not from when this process
        // looked: a reply found on a late wake-up was on time if it was sent in time.
        if let Some(c) = reply.filter(|c| paced && c.sent_ns > deadline_ns) {
            log::debug!(
                "plant: command {} sent {} ns after its deadline",
                c.seq,
                c.sent_ns - deadline_ns
            );
            self.stale += 1;
            late = true;
            reply = None;
        }
        let mut end_after = None;
        match reply {
            Some(c) => {
                // The rate limits count from the node's previous command when it was for the
                // previous tick; from the actuators' rest (the plant applies 0 until the
                // first command) when the node has not commanded yet: a first command beyond
                // the rate from 0 is refused like any other, not clamped uncounted. After a
                // gap or a fault there is no such reference: the plant rejoins the node's
                // command at the rate limits instead (`Limits::toward`).
                let prev = match self.last {
                    _ if self.monitor.in_fault() => None,
                    Some(l) => (l.seq + 1 == c.seq).then_some((l.tau_x, l.tau_z)),
                    None => Some(self.previous),
                };
                let precision = if c.precision_bits == 32 { "f32" } else { "f64" };
                match self.limits.check((c.tau_x, c.tau_z), prev, precision) {
                    Some(why) => {
                        self.monitor.bad_command(k, t, why);
                        self.applied = self.opts.safe_command;
                    }
                    None => {
                        if self.monitor.answered(k) {
                            log::warn!("plant: the controller answers again at tick {k}; resuming");
                        }
                        self.restarting = false;
                        self.applied = (c.tau_x, c.tau_z);
                        if self.node_pids.last() != Some(&c.node_pid) {
                            self.node_pids.push(c.node_pid);
                        }
                    }
                }
                if let Some(tc) = self.link.target_cost(c.seq) {
                    self.target.record(k, tc);
                }
                self.step_ns_sum += c.step_ns as f64;
                self.answered += 1;
                self.precision_bits = c.precision_bits;
                self.fallbacks += usize::from(c.status == STATUS_QP_FALLBACK);
                self.budget_exits += usize::from(c.status == STATUS_BUDGET_EXIT);
                if c.status == STATUS_INVALID_MEASUREMENT {
                    self.refused += 1;
                    self.refused_ticks.push(k);
                }
                self.not_optimal += usize::from(c.status != 0);
                self.waypoints_reached = c.waypoints_reached as usize;
                self.last = Some(c);
            }
            None => {
                self.deadline_misses += 1;
                if peer == Peer::Unknown {
                    peer = self.peer();
                }
                let timed_out = !paced;
                // A paced tick the plant itself began at or past its deadline (catching up
                // after the plant was paused, or a late start on a loaded machine) gave the
                // node no time: the miss is the plant's, not the node's silence. (Counting it
                // as silence declared a node `stalled` after a 1 s SIGSTOP of the plant when
                // the node's late answers did not come in 5 of the catch-up ticks.)
                let plant_late = paced && sent_ns >= deadline_ns;
                if !plant_late || peer == Peer::Gone {
                    self.monitor
                        .missed(k, t, late, peer, timed_out, self.opts.stall_ticks);
                }
                // Otherwise: zero-order hold of the last command.
            }
        }
        if self.monitor.in_fault() {
            self.applied = self.opts.safe_command;
            match self.opts.on_fault {
                OnFault::Stop => {
                    let f = self.monitor.faults.last();
                    end_after = Some(format!(
                        "controller fault `{}` at tick {k} (t = {t:.1} s)",
                        f.map_or("?", |f| f.kind.as_str())
                    ));
                }
                OnFault::Wait => {
                    if self
                        .monitor
                        .fault_age()
                        .is_some_and(|a| a > self.opts.reconnect_timeout)
                    {
                        end_after = Some(format!(
                            "no controller node answered within {:.1} s after the fault at tick {}",
                            self.opts.reconnect_timeout.as_secs_f64(),
                            self.monitor.faults.last().map_or(k, |f| f.tick)
                        ));
                    }
                }
            }
        }
        if k == MEMORY_WARMUP_TICKS {
            // After the tick's command is in hand: two /proc reads must not cost a deadline.
            self.memory.plant_rss_kib_start = rss_kib(std::process::id());
            self.memory.node_rss_kib_start = self.child.pid().and_then(rss_kib);
        }
        let command = self.limits.toward(self.previous, self.applied, self.precision());
        self.previous = command;
        let tele = self.last.unwrap_or_default();
        let this_tick = self.monitor.last_answered() == Some(k);
        Ok(Exchange {
            command: Some(command),
            telemetry: TickTelemetry {
                psi_d: tele.psi_d,
                u_d: tele.u_d,
                y_e: tele.y_e,
                leg: tele.leg as usize,
                pc: tele.pc,
                qp_iter_heading: if this_tick { tele.qp_iter_heading } else { 0 },
                qp_iter_surge: if this_tick { tele.qp_iter_surge } else { 0 },
            },
            end_after,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hil::options::{Link, NodeSource, SharedMemory};
    use plant_sim::stepping::{run_loop, RowSink};
    use plant_sim::Precision;
    use shm_bridge::{LinkError, WaitMode, COMMAND_STEP};

    /// A link whose node answers every state at once, but which hands each answer to the
    /// plant only after the tick's deadline (a late wake-up). The answers to even ticks were
    /// sent right after their state (on time); those to odd ticks after the deadline.
    struct LateLookLink {
        period_ns: u64,
        pending: Option<(StateMsg, u64)>,
        run_id: u64,
        ready: bool,
    }

    impl PlantLink for LateLookLink {
        fn offer_config(&mut self) -> Result<(), LinkError> {
            Ok(())
        }
        fn send_state(&mut self, s: &StateMsg) -> Result<(), LinkError> {
            self.pending = Some((*s, monotonic_ns()));
            Ok(())
        }
        fn recv_command(
            &mut self,
            deadline: Instant,
            _: &dyn Fn() -> bool,
        ) -> Result<Option<CommandMsg>, LinkError> {
            if !self.ready {
                self.ready = true;
                return Ok(Some(CommandMsg::ready(self.run_id, 64)));
            }
            let Some((s, sent)) = self.pending.take() else {
                return Ok(None);
            };
            // Look late: past the tick's deadline (at most one period after the state).
            let look = (deadline + Duration::from_micros(300)).max(Instant::now());
            while Instant::now() < look {
                std::hint::spin_loop();
            }
            let on_time = s.seq % 2 == 0;
            Ok(Some(CommandMsg {
                run_id: self.run_id,
                seq: s.seq,
                t: s.t,
                kind: COMMAND_STEP,
                precision_bits: 64,
                sent_ns: if on_time {
                    sent + self.period_ns / 10
                } else {
                    monotonic_ns()
                },
                ..CommandMsg::default()
            }))
        }
        fn node(&mut self) -> Peer {
            Peer::Alive
        }
        fn name(&self) -> String {
            "late-look test link".into()
        }
    }

    fn options(rate_scale: f64) -> HilOptions {
        let link = Link::SharedMemory(SharedMemory {
            node: NodeSource::Spawn(Precision::F64),
            wait: WaitMode::Poll,
        });
        let mut o = HilOptions::new(link, controller::ControllerKind::Mbd, HilMode::Paced);
        o.rate_scale = rate_scale;
        o.connect_timeout = Duration::from_secs(1);
        o.reconnect_timeout = Duration::from_secs(1);
        o.stall_ticks = 1_000_000;
        o
    }

    /// A miss is judged from when the node sent the command against the tick's deadline,
    /// not from when the plant looked: every answer here is seen after its deadline, and
    /// only the ones sent after it are misses.
    #[test]
    fn a_miss_is_the_command_sent_after_the_deadline_not_the_one_seen_late() {
        let mut sc = Scenario::builtin("paper").unwrap();
        sc.duration = 4.0; // 40 ticks
                           // A 50 ms period: an on-time answer is stamped 5 ms after its state, so it counts on
                           // time unless the plant itself starts a tick 45 ms late. At 5 ms (2 ms of slack) a
                           // loaded machine's late starts made 1 to 14 of the even ticks misses.
        let opts = options(2.0);
        let run_id = 7;
        let link = LateLookLink {
            period_ns: 50_000_000,
            pending: None,
            run_id,
            ready: false,
        };
        let mut port = HilPort::new(link, &opts, &sc, run_id, ChildGuard::none());
        let stop = plant_sim::Never;
        port.connect(&stop).unwrap();
        let mut sink = RowSink::new(None, true, false).unwrap();
        let end = run_loop(&sc, None, &mut port, &mut sink, &stop).unwrap();
        assert_eq!(end.ticks, 40);
        // Every odd tick is a miss. An even tick can be one only if the plant itself began it
        // more than 45 ms late (its answer is stamped 5 ms after the state), which the pacer
        // counts as an overrun (late by more than half the period): a loaded machine made
        // 21 of 40 once. So the misses beyond the 20 are bounded by the plant's overruns.
        let extra = port
            .deadline_misses
            .checked_sub(20)
            .expect("every odd tick is a miss");
        assert!(
            extra <= port.pacer.overruns,
            "{extra} even ticks missed, {} overruns",
            port.pacer.overruns
        );
        assert_eq!(port.stale, port.deadline_misses, "the late commands are dropped");
        assert_eq!(
            port.answered,
            40 - port.deadline_misses,
            "the other commands were on time"
        );
    }
}
