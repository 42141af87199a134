//! The serial plant link: the plant's end of a byte link to a node ([`SerialPlant`]) over
//! any [`ByteStream`], with its framing, retries and counts.

use super::stream::{failed, is_gone, ByteStream, READ_SLICE, RESEND_AFTER};
use crate::clock::monotonic_ns;
use crate::link::{FrameCounts, LinkError, Peer, PlantLink, TargetCost};
use crate::messages::{CommandMsg, ConfigMsg, StateMsg};
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use wire::{CostUnit, Decoder, Message, COMMAND_READY, COMMAND_STEP, MAX_FRAME, STATE_RUN};

/// While no READY came: how often the configuration is sent again.
const CONFIG_REPEAT: Duration = Duration::from_secs(1);
/// The least time between two resends asked for by broken frames or NAKs (beyond the last
/// frame's time on the line): a board that floods garbage or NAKs gets one resend per
/// frame time, not one per frame it sends, so the plant's writes never outrun the line.
const RESEND_GAP: Duration = Duration::from_millis(1);
/// A state and its command on the line (76 and 89 bytes, and their leading zeros), for the
/// resend time.
const ROUND_TRIP_BYTES: usize = 170;
/// The plant's end of a byte link to a node.
pub struct SerialPlant<S: ByteStream> {
    stream: S,
    config: Vec<u8>,
    run_id: u64,
    config_sent: Option<Instant>,
    ready: bool,
    /// The last frame sent, after the 0x00 that goes before every frame.
    last_sent: Vec<u8>,
    /// When the last frame was written.
    last_write: Option<Instant>,
    /// A resend a broken frame or a NAK asked for, not made yet (within [`RESEND_GAP`]).
    owed: bool,
    /// The seq of the state sent last while its command has not come.
    awaiting: Option<u64>,
    /// How long a state may wait for its command before it is sent again.
    resend_after: Duration,
    decoder: Box<Decoder<MAX_FRAME>>,
    pending: VecDeque<CommandMsg>,
    /// The cost of the last command received, by its seq.
    cost: Option<(u64, TargetCost)>,
    counts: FrameCounts,
    /// The stream ended or failed: the node is gone.
    gone: bool,
    /// The node was killed and started again ([`PlantLink::restart_node`]) and the new one
    /// has not answered the configuration yet: the killed one is gone.
    replaced: bool,
}

impl<S: ByteStream> SerialPlant<S> {
    /// A link over `stream` serving the run of configuration `cfg`; `period`: the node
    /// keeps this period itself (a paced run), else it answers each state at once.
    pub fn new(stream: S, cfg: &ConfigMsg, period: Option<Duration>) -> Result<Self, LinkError> {
        let mut wire_cfg = cfg
            .to_wire()
            .map_err(|f| LinkError::Invalid(format!("bad configuration field `{f}`")))?;
        wire_cfg.period_ns = period.map_or(0, |p| p.as_nanos().clamp(1, u64::MAX as u128) as u64);
        let config = leading_zero_frame(&Message::Config(wire_cfg))
            .map_err(|_| LinkError::Invalid("the configuration does not fit a frame".into()))?;
        // A node that keeps the period answers half a period after the state is due.
        let resend_after =
            RESEND_AFTER + period.map_or(Duration::ZERO, |p| p / 2) + 2 * stream.line_time(ROUND_TRIP_BYTES);
        Ok(SerialPlant {
            stream,
            config,
            run_id: cfg.run_id,
            config_sent: None,
            ready: false,
            last_sent: Vec::new(),
            last_write: None,
            owed: false,
            awaiting: None,
            resend_after,
            decoder: Box::new(Decoder::new()),
            pending: VecDeque::new(),
            cost: None,
            counts: FrameCounts::default(),
            gone: false,
            replaced: false,
        })
    }

    /// The stream (for a test's look at it).
    pub fn stream(&mut self) -> &mut S {
        &mut self.stream
    }

    fn send(&mut self, frame: Vec<u8>) -> Result<(), LinkError> {
        self.last_sent = frame;
        self.write_last()
    }

    fn write_last(&mut self) -> Result<(), LinkError> {
        if self.gone {
            // The node is gone: the tick finds no answer and the plant's fault monitor
            // asks `node()`, which says so.
            return Ok(());
        }
        self.last_write = Some(Instant::now());
        self.owed = false;
        match self.stream.write_all(&self.last_sent) {
            Ok(()) => Ok(()),
            Err(e) if is_gone(&e) => {
                self.gone = true;
                Ok(())
            }
            // A device that does not take the frame in time (a board that does not read):
            // the frame is lost, and the resend time sends it again.
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                self.counts.write_timeouts += 1;
                Ok(())
            }
            Err(e) => Err(failed(&format!("write to {}", self.stream.name()), e)),
        }
    }

    /// A broken frame or a NAK asks for the last frame again: sent now, or once the last
    /// write is [`RESEND_GAP`] and its line time old (one resend for all that ask meanwhile).
    fn ask_resend(&mut self) -> Result<(), LinkError> {
        if self.last_sent.is_empty() {
            return Ok(());
        }
        self.owed = true;
        self.resend_when_due()
    }

    /// The owed resend if its time has come, and the resend of a state whose command did
    /// not come within the resend time (the line lost a frame whole, or its closing zero).
    fn resend_when_due(&mut self) -> Result<(), LinkError> {
        let since = self.last_write.map_or(Duration::MAX, |w| w.elapsed());
        if self.owed && since >= RESEND_GAP + self.stream.line_time(self.last_sent.len()) {
            self.counts.resent += 1;
            return self.write_last();
        }
        if let Some(seq) = self.awaiting.filter(|_| since >= self.resend_after) {
            log::debug!(
                "plant: no command for state {seq} {:.1} ms after it was sent; sending it again",
                since.as_secs_f64() * 1e3
            );
            self.counts.timeouts += 1;
            self.counts.resent += 1;
            return self.write_last();
        }
        Ok(())
    }

    /// How long until [`Self::resend_when_due`] has something to do (at most `cap`).
    fn until_resend(&self, cap: Duration) -> Duration {
        let since = self.last_write.map_or(Duration::MAX, |w| w.elapsed());
        let mut wait = cap;
        if self.owed {
            let gap = RESEND_GAP + self.stream.line_time(self.last_sent.len());
            wait = wait.min(gap.saturating_sub(since));
        }
        if self.awaiting.is_some() {
            wait = wait.min(self.resend_after.saturating_sub(since));
        }
        wait
    }

    fn take(&mut self, m: Message) -> Result<(), LinkError> {
        match m {
            Message::Command(c) => {
                self.counts.received += 1;
                if c.run_id == self.run_id && c.kind == COMMAND_STEP && self.awaiting == Some(c.seq) {
                    // The state is answered: neither a timeout nor an owed resend is due.
                    self.awaiting = None;
                    self.owed = false;
                }
                if c.run_id == self.run_id && c.kind == COMMAND_READY {
                    self.ready = true;
                    self.replaced = false;
                }
                if c.kind == COMMAND_STEP {
                    let unit = match c.cost_unit {
                        CostUnit::Instructions => Some("instructions"),
                        CostUnit::Cycles => Some("cycles"),
                        CostUnit::None => None,
                    };
                    self.cost = unit.map(|unit| {
                        (
                            c.seq,
                            TargetCost {
                                unit,
                                count: c.cost as u64,
                            },
                        )
                    });
                }
                self.pending
                    .push_back(CommandMsg::from_wire(&c, self.stream.pid(), monotonic_ns()));
            }
            Message::Nak => {
                self.counts.received += 1;
                self.counts.naks += 1;
                self.ask_resend()?;
            }
            // Not for the plant: a node never sends these.
            Message::Config(_) | Message::State(_) => self.counts.received += 1,
        }
        Ok(())
    }
}

/// `m`'s frame after a 0x00 of its own (an empty frame, which a receiver ignores): a frame
/// whose closing zero the line ate then ends at the next frame's start, and only it is
/// lost.
fn leading_zero_frame(m: &Message) -> Result<Vec<u8>, wire::BufferTooSmall> {
    let mut buf = vec![0u8; MAX_FRAME + 1];
    let len = wire::encode(m, &mut buf[1..])?.len();
    buf.truncate(1 + len);
    Ok(buf)
}

impl<S: ByteStream> PlantLink for SerialPlant<S> {
    fn offer_config(&mut self) -> Result<(), LinkError> {
        // Not every millisecond as on shared memory: the frame is 900 bytes of a serial
        // line. Once, and again every second until the node's READY.
        let due = match self.config_sent {
            None => true,
            Some(at) => !self.ready && at.elapsed() >= CONFIG_REPEAT,
        };
        if due {
            self.config_sent = Some(Instant::now());
            self.awaiting = None;
            self.send(self.config.clone())?;
        }
        Ok(())
    }

    fn send_state(&mut self, s: &StateMsg) -> Result<(), LinkError> {
        let frame = leading_zero_frame(&Message::State(s.to_wire()))
            .map_err(|_| LinkError::Failed("a state does not fit a frame".into()))?;
        if self.replaced {
            // A node started again knows no run until its handshake: the state goes again
            // once it is ready (the plant re-sends it on the READY).
            self.awaiting = None;
            return Ok(());
        }
        // A state of the run waits for its command; the end of the run for nothing.
        self.awaiting = (s.status == STATE_RUN).then_some(s.seq);
        self.send(frame)
    }

    fn recv_command(
        &mut self,
        deadline: Instant,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<CommandMsg>, LinkError> {
        let mut buf = [0u8; 512];
        // Past the deadline, one read that does not block before the tick is declared
        // missed: the deadline may have passed while this process was stopped (SIGSTOP) or
        // its wait was interrupted (SIGCONT), with the node's answer waiting in the socket.
        let mut last_look = false;
        loop {
            if let Some(c) = self.pending.pop_front() {
                return Ok(Some(c));
            }
            if self.gone && !self.ready {
                // Gone before its handshake: no run to fault, a node that never was.
                return Err(LinkError::Failed(format!(
                    "{} is gone before the node's handshake{}",
                    self.stream.name(),
                    self.stream.why_gone()
                )));
            }
            if self.gone || stop() {
                return Ok(None);
            }
            let past = Instant::now() >= deadline;
            if past && last_look {
                return Ok(None);
            }
            last_look = past;
            self.resend_when_due()?;
            let wait = self.until_resend(deadline.saturating_duration_since(Instant::now()).min(READ_SLICE));
            match self.stream.read_timeout(&mut buf, wait) {
                Ok(n) => {
                    for &b in &buf[..n] {
                        match self.decoder.feed(b) {
                            None => {}
                            Some(Ok(m)) => self.take(m)?,
                            Some(Err(e)) => {
                                self.counts.dropped += 1;
                                log::debug!("plant: a broken frame from the node ({e:?}); asking again");
                                self.ask_resend()?;
                            }
                        }
                    }
                }
                Err(e) if is_gone(&e) => self.gone = true,
                Err(e) => return Err(failed(&format!("read from {}", self.stream.name()), e)),
            }
        }
    }

    fn node(&mut self) -> Peer {
        match self.stream.peer() {
            Peer::Gone => Peer::Gone,
            _ if self.gone || self.replaced => Peer::Gone,
            p => p,
        }
    }

    fn restart_node(&mut self) -> Result<bool, LinkError> {
        if !self.stream.restart()? {
            return Ok(false);
        }
        // A new node on a new stream: nothing of the old one's framing, answers or wait.
        self.config_sent = None;
        self.ready = false;
        self.replaced = true;
        self.last_sent.clear();
        self.last_write = None;
        self.owed = false;
        self.awaiting = None;
        *self.decoder = Decoder::new();
        self.pending.clear();
        self.cost = None;
        self.gone = false;
        Ok(true)
    }

    fn name(&self) -> String {
        self.stream.name()
    }

    fn target_cost(&mut self, seq: u64) -> Option<TargetCost> {
        self.cost.filter(|(s, _)| *s == seq).map(|(_, c)| c)
    }

    fn frame_counts(&self) -> Option<FrameCounts> {
        Some(self.counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::STATE_RUN;
    use controller::{ControllerKind, ParamSet};
    use std::io::ErrorKind;

    /// A node in memory: answers a configuration with READY and a state with its command,
    /// as the firmware does, with faults on order.
    #[derive(Default)]
    struct MockNode {
        decoder: Decoder<MAX_FRAME>,
        rx: VecDeque<u8>,
        last: Vec<u8>,
        /// Flip a bit of the next answer.
        corrupt_next: bool,
        /// Answer the next frame with a NAK.
        nak_next: bool,
        /// Lose the next answer whole (or its closing zero): nothing comes.
        lose_next: bool,
        /// Close the stream after this many answers.
        close_after: Option<usize>,
        answers: usize,
        states_seen: usize,
        /// Reads that return nothing first, each sleeping until the caller's timeout has
        /// passed (a wait interrupted by SIGCONT after the process was stopped past it).
        interrupted_reads: usize,
    }

    impl MockNode {
        fn answer(&mut self, m: &Message) {
            let mut buf = [0u8; MAX_FRAME];
            let mut f = wire::encode(m, &mut buf).unwrap().to_vec();
            self.last = f.clone();
            if std::mem::take(&mut self.lose_next) {
                self.answers += 1;
                return;
            }
            if std::mem::take(&mut self.corrupt_next) {
                f[4] ^= 0x10;
            }
            self.rx.extend(f);
            self.answers += 1;
        }
    }

    impl ByteStream for MockNode {
        fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
            if self.interrupted_reads > 0 && !timeout.is_zero() {
                self.interrupted_reads -= 1;
                std::thread::sleep(timeout);
                return Ok(0);
            }
            if self.rx.is_empty() && self.close_after.is_some_and(|n| self.answers >= n) {
                return Err(ErrorKind::UnexpectedEof.into());
            }
            let n = buf.len().min(self.rx.len());
            for b in buf.iter_mut().take(n) {
                *b = self.rx.pop_front().unwrap();
            }
            Ok(n)
        }

        fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
            for &b in bytes {
                let Some(r) = self.decoder.feed(b) else { continue };
                if std::mem::take(&mut self.nak_next) {
                    self.answer(&Message::Nak);
                    continue;
                }
                match r {
                    Err(_) => self.answer(&Message::Nak),
                    Ok(Message::Config(c)) => {
                        self.answer(&Message::Command(wire::Command::ready(c.run_id, 32)))
                    }
                    Ok(Message::State(s)) => {
                        self.states_seen += 1;
                        self.answer(&Message::Command(wire::Command {
                            run_id: s.run_id,
                            seq: s.seq,
                            t: s.t,
                            tau_x: s.t,
                            cost: 1000 + s.seq as u32,
                            cost_unit: CostUnit::Instructions,
                            ..wire::Command::default()
                        }))
                    }
                    Ok(Message::Nak) => {
                        let last = self.last.clone();
                        self.rx.extend(last);
                    }
                    Ok(Message::Command(_)) => {}
                }
            }
            Ok(())
        }

        fn peer(&mut self) -> Peer {
            Peer::Unknown
        }

        fn pid(&self) -> u32 {
            4242
        }

        fn name(&self) -> String {
            "mock".into()
        }
    }

    fn link(node: MockNode) -> SerialPlant<MockNode> {
        let c = controller::selftest::paper_config::<f64>(ControllerKind::Mbd);
        SerialPlant::new(node, &ConfigMsg::encode(7, ParamSet::Cs2, &c), None).unwrap()
    }

    fn soon() -> Instant {
        Instant::now() + Duration::from_millis(50)
    }

    fn state(seq: u64) -> StateMsg {
        StateMsg {
            run_id: 7,
            seq,
            t: seq as f64 / 10.0,
            status: STATE_RUN,
            ..StateMsg::default()
        }
    }

    fn handshake(l: &mut SerialPlant<MockNode>) {
        l.offer_config().unwrap();
        let c = l.recv_command(soon(), &|| false).unwrap().unwrap();
        assert_eq!(
            (c.run_id, c.kind, c.precision_bits, c.node_pid),
            (7, COMMAND_READY, 32, 4242)
        );
        // Offered again after READY: nothing is sent.
        l.offer_config().unwrap();
        assert_eq!(l.recv_command(soon(), &|| false).unwrap(), None);
    }

    #[test]
    fn a_tick_carries_its_command_and_the_targets_cost() {
        let mut l = link(MockNode::default());
        handshake(&mut l);
        l.send_state(&state(3)).unwrap();
        let c = l.recv_command(soon(), &|| false).unwrap().unwrap();
        assert_eq!((c.seq, c.tau_x, c.kind), (3, 0.3, COMMAND_STEP));
        assert_eq!(
            l.target_cost(3),
            Some(TargetCost {
                unit: "instructions",
                count: 1003
            })
        );
        assert_eq!(l.target_cost(2), None, "only for the state it answered");
        assert_eq!(l.frame_counts().unwrap().dropped, 0);
    }

    #[test]
    fn an_answer_waiting_when_a_stopped_plant_wakes_past_its_deadline_is_taken() {
        let mut l = link(MockNode::default());
        handshake(&mut l);
        l.send_state(&state(4)).unwrap();
        // The command is in the stream; the plant's blocking read returns nothing and the
        // deadline has passed by then (the plant was stopped through it).
        l.stream().interrupted_reads = 1;
        let deadline = Instant::now() + Duration::from_millis(20);
        let c = l.recv_command(deadline, &|| false).unwrap();
        assert_eq!(c.map(|c| c.seq), Some(4), "the waiting answer, not a missed tick");
    }

    #[test]
    fn a_broken_command_is_dropped_and_the_state_sent_again() {
        let mut l = link(MockNode::default());
        handshake(&mut l);
        l.stream().corrupt_next = true;
        l.send_state(&state(1)).unwrap();
        let c = l.recv_command(soon(), &|| false).unwrap().unwrap();
        assert_eq!(c.seq, 1);
        let n = l.frame_counts().unwrap();
        assert_eq!((n.dropped, n.resent, n.naks), (1, 1, 0));
        assert_eq!(l.stream().states_seen, 2, "the state went twice");
    }

    #[test]
    fn a_nak_makes_the_plant_send_its_last_frame_again() {
        let mut l = link(MockNode::default());
        handshake(&mut l);
        l.stream().nak_next = true;
        l.send_state(&state(5)).unwrap();
        let c = l.recv_command(soon(), &|| false).unwrap().unwrap();
        assert_eq!(c.seq, 5);
        let n = l.frame_counts().unwrap();
        assert_eq!((n.dropped, n.resent, n.naks), (0, 1, 1));
    }

    #[test]
    fn a_state_whose_answer_the_line_lost_is_sent_again_after_the_resend_time() {
        let mut l = link(MockNode::default());
        handshake(&mut l);
        l.stream().lose_next = true;
        l.send_state(&state(6)).unwrap();
        let c = l
            .recv_command(Instant::now() + 4 * RESEND_AFTER, &|| false)
            .unwrap()
            .unwrap();
        assert_eq!(c.seq, 6);
        let n = l.frame_counts().unwrap();
        assert_eq!((n.dropped, n.naks, n.timeouts, n.resent), (0, 0, 1, 1));
        assert_eq!(l.stream().states_seen, 2, "the state went twice");
        // Answered: no resend is due any more.
        assert_eq!(
            l.recv_command(Instant::now() + 2 * RESEND_AFTER, &|| false)
                .unwrap(),
            None
        );
        assert_eq!(l.frame_counts().unwrap().resent, 1);
    }

    #[test]
    fn a_node_gone_before_its_handshake_is_an_error_after_it_a_dead_peer() {
        let mut l = link(MockNode {
            close_after: Some(0),
            ..MockNode::default()
        });
        // The configuration goes out; the READY is lost with the stream.
        l.offer_config().unwrap();
        l.stream().rx.clear();
        let e = l.recv_command(soon(), &|| false).unwrap_err();
        assert!(e.to_string().contains("gone before the node's handshake"), "{e}");

        let mut l = link(MockNode {
            close_after: Some(2),
            ..MockNode::default()
        });
        handshake(&mut l);
        l.send_state(&state(0)).unwrap();
        assert!(l.recv_command(soon(), &|| false).unwrap().is_some());
        l.send_state(&state(1)).unwrap();
        l.stream().rx.clear(); // its answer is lost with the stream
        assert_eq!(l.recv_command(soon(), &|| false).unwrap(), None);
        assert_eq!(l.node(), Peer::Gone);
        // Sending to a gone node is no error: the tick finds no answer, the monitor `died`.
        l.send_state(&state(2)).unwrap();
    }
}
