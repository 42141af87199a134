//! The plant's end of a byte link ([`SerialPlant`]): the frames of the `wire` crate over a
//! byte stream ([`ByteStream`]) to a node on a microcontroller, emulated ([`QemuNode`]: QEMU's
//! mps2-an386 with its UART on a unix socket) or real (a serial device).
//!
//! Retries: a frame that arrives broken is dropped and counted, and the plant sends its last
//! frame again (the node answers a repeated state with the command it computed already); a
//! NAK from the node (a frame of the plant's arrived broken there) makes the plant send its
//! last frame again too. So a flipped bit costs a round trip, not a tick.

use crate::clock::monotonic_ns;
use crate::link::{FrameCounts, LinkError, Peer, PlantLink, TargetCost};
use crate::messages::{CommandMsg, ConfigMsg, StateMsg};
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use wire::{CostUnit, Decoder, Message, COMMAND_READY, COMMAND_STEP, MAX_FRAME};

/// The longest a read waits before the stop flag and the deadline are looked at again.
const READ_SLICE: Duration = Duration::from_millis(20);
/// While no READY came: how often the configuration is sent again.
const CONFIG_REPEAT: Duration = Duration::from_secs(1);

/// A byte stream to a node.
pub trait ByteStream {
    /// Reads what is there into `buf`, waiting `timeout` at most: `Ok(0)` when nothing came,
    /// `Err` with [`ErrorKind::UnexpectedEof`] when the other end closed.
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize>;
    /// Writes all of `bytes`.
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()>;
    /// What is known of the node's process or device.
    fn peer(&mut self) -> Peer;
    /// The node's process id, if it is a process of this machine (QEMU's), else 0.
    fn pid(&self) -> u32;
    /// Where it goes, for messages and summary.json.
    fn name(&self) -> String;
    /// What is known of why the other end went (for an error message).
    fn why_gone(&mut self) -> String {
        String::new()
    }
}

/// The plant's end of a byte link to a node.
pub struct SerialPlant<S: ByteStream> {
    stream: S,
    config: Vec<u8>,
    run_id: u64,
    config_sent: Option<Instant>,
    ready: bool,
    last_sent: Vec<u8>,
    decoder: Box<Decoder<MAX_FRAME>>,
    pending: VecDeque<CommandMsg>,
    /// The cost of the last command received, by its seq.
    cost: Option<(u64, TargetCost)>,
    counts: FrameCounts,
    /// The stream ended or failed: the node is gone.
    gone: bool,
}

fn failed(what: &str, e: std::io::Error) -> LinkError {
    LinkError::Failed(format!("{what}: {e}"))
}

impl<S: ByteStream> SerialPlant<S> {
    /// A link over `stream` serving the run of configuration `cfg`; `period`: the node
    /// keeps this period itself (a paced run), else it answers each state at once.
    pub fn new(stream: S, cfg: &ConfigMsg, period: Option<Duration>) -> Result<Self, LinkError> {
        let mut wire_cfg = cfg
            .to_wire()
            .map_err(|f| LinkError::Invalid(format!("bad configuration field `{f}`")))?;
        wire_cfg.period_ns = period.map_or(0, |p| p.as_nanos().clamp(1, u64::MAX as u128) as u64);
        let mut buf = vec![0u8; MAX_FRAME];
        let config = wire::encode(&Message::Config(wire_cfg), &mut buf)
            .map_err(|_| LinkError::Invalid("the configuration does not fit a frame".into()))?
            .to_vec();
        Ok(SerialPlant {
            stream,
            config,
            run_id: cfg.run_id,
            config_sent: None,
            ready: false,
            last_sent: Vec::new(),
            decoder: Box::new(Decoder::new()),
            pending: VecDeque::new(),
            cost: None,
            counts: FrameCounts::default(),
            gone: false,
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
        match self.stream.write_all(&self.last_sent) {
            Ok(()) => Ok(()),
            Err(e) if is_gone(&e) => {
                self.gone = true;
                Ok(())
            }
            Err(e) => Err(failed(&format!("write to {}", self.stream.name()), e)),
        }
    }

    fn resend(&mut self) -> Result<(), LinkError> {
        if self.last_sent.is_empty() {
            return Ok(());
        }
        self.counts.resent += 1;
        self.write_last()
    }

    fn take(&mut self, m: Message) -> Result<(), LinkError> {
        match m {
            Message::Command(c) => {
                self.counts.received += 1;
                if c.run_id == self.run_id && c.kind == COMMAND_READY {
                    self.ready = true;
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
                self.resend()?;
            }
            // Not for the plant: a node never sends these.
            Message::Config(_) | Message::State(_) => self.counts.received += 1,
        }
        Ok(())
    }
}

fn is_gone(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::UnexpectedEof | ErrorKind::BrokenPipe | ErrorKind::ConnectionReset
    )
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
            self.send(self.config.clone())?;
        }
        Ok(())
    }

    fn send_state(&mut self, s: &StateMsg) -> Result<(), LinkError> {
        let mut buf = [0u8; MAX_FRAME];
        let frame = wire::encode(&Message::State(s.to_wire()), &mut buf)
            .map_err(|_| LinkError::Failed("a state does not fit a frame".into()))?
            .to_vec();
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
            let wait = deadline.saturating_duration_since(Instant::now()).min(READ_SLICE);
            match self.stream.read_timeout(&mut buf, wait) {
                Ok(n) => {
                    for &b in &buf[..n] {
                        match self.decoder.feed(b) {
                            None => {}
                            Some(Ok(m)) => self.take(m)?,
                            Some(Err(e)) => {
                                self.counts.dropped += 1;
                                log::debug!("plant: a broken frame from the node ({e:?}); asking again");
                                self.resend()?;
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
            _ if self.gone => Peer::Gone,
            p => p,
        }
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

/// The node firmware under QEMU (`qemu-system-arm -machine mps2-an386`, deterministic
/// `-icount shift=0`), its UART0 on a unix socket of its own (a fresh path per run: two
/// runs at once never meet). QEMU is killed when this is dropped (the end of a run, a
/// fault, an error, a stop on a signal).
pub struct QemuNode {
    child: Child,
    stream: UnixStream,
    socket: PathBuf,
    log: PathBuf,
    elf: PathBuf,
}

/// The QEMU binary.
pub const QEMU: &str = "qemu-system-arm";

impl QemuNode {
    /// Starts QEMU on the node ELF `elf` and connects to its UART within `timeout`.
    /// `realtime`: the guest's clock follows the wall clock while it sleeps (`-icount
    /// shift=0`, for a node that keeps a period); else it runs only with the instructions
    /// (`shift=0,sleep=off`: lockstep, as fast as QEMU goes). Instructions are counted
    /// exactly either way.
    pub fn start(elf: &Path, timeout: Duration, realtime: bool) -> Result<Self, LinkError> {
        let dir = std::env::temp_dir();
        let tag = format!("mbd-qemu-{}-{:08x}", std::process::id(), rand::random::<u32>());
        let socket = dir.join(format!("{tag}.sock"));
        let log = dir.join(format!("{tag}.log"));
        let log_file =
            std::fs::File::create(&log).map_err(|e| failed(&format!("create {}", log.display()), e))?;
        let log_err = log_file
            .try_clone()
            .map_err(|e| failed(&format!("open {}", log.display()), e))?;
        let mut cmd = Command::new(QEMU);
        cmd.args([
            "-machine",
            "mps2-an386",
            "-cpu",
            "cortex-m4",
            "-display",
            "none",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            if realtime { "shift=0" } else { "shift=0,sleep=off" },
            "-kernel",
        ])
        .arg(elf)
        .arg("-serial")
        .arg(format!("unix:{},server=on,wait=on", socket.display()))
        .stdin(Stdio::null())
        .stdout(log_file)
        .stderr(log_err);
        // Its own process group: a Ctrl-C at the terminal reaches the plant only, which ends
        // the run at a tick boundary and kills QEMU itself.
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        // And if the plant dies without a word (SIGKILL), the kernel kills QEMU.
        die_with_parent(&mut cmd);
        let child = cmd.spawn().map_err(|e| {
            let _ = std::fs::remove_file(&log);
            if e.kind() == ErrorKind::NotFound {
                LinkError::Invalid(format!(
                    "{QEMU} not found (install it: apt-get install qemu-system-arm)"
                ))
            } else {
                failed(&format!("cannot start {QEMU}"), e)
            }
        })?;
        let mut guard = Starting {
            child: Some(child),
            socket: socket.clone(),
            log: log.clone(),
        };
        let until = Instant::now() + timeout;
        let stream = loop {
            if let Ok(s) = UnixStream::connect(&socket) {
                break s;
            }
            let exited = guard.child.as_mut().and_then(|c| c.try_wait().ok().flatten());
            if let Some(status) = exited {
                let text = std::fs::read_to_string(&log).unwrap_or_default();
                return Err(LinkError::Failed(format!(
                    "{QEMU} exited ({status}) before its UART was up: {}",
                    text.trim()
                )));
            }
            if Instant::now() >= until {
                return Err(LinkError::Failed(format!(
                    "{QEMU} did not open its UART socket {} within {:.1} s",
                    socket.display(),
                    timeout.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let child = guard
            .child
            .take()
            .ok_or_else(|| LinkError::Failed("qemu".into()))?;
        Ok(QemuNode {
            child,
            stream,
            socket,
            log,
            elf: elf.to_path_buf(),
        })
    }

    /// The unix socket of its UART.
    pub fn socket(&self) -> &Path {
        &self.socket
    }

    /// QEMU's semihosting output so far (the node's log lines).
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

/// Makes the child `cmd` starts get SIGKILL when this process's thread that started it
/// ends (the plant starts QEMU from its main thread: when the plant ends, however).
#[allow(unsafe_code)]
fn die_with_parent(cmd: &mut Command) {
    let parent = rustix::process::getpid();
    let hook = move || {
        rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::KILL))?;
        // The plant died between the fork and the line above: go now.
        if rustix::process::getppid() != Some(parent) {
            return Err(std::io::Error::other("the plant is gone"));
        }
        Ok(())
    };
    // SAFETY: the hook runs in the child between fork and exec; it makes three system calls
    // (prctl, getppid; getpid's value is copied in), allocates nothing but on its error
    // path after which the child only exits, and takes no lock.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(cmd, hook);
    }
}

/// QEMU while it starts: killed if the start fails.
struct Starting {
    child: Option<Child>,
    socket: PathBuf,
    log: PathBuf,
}

impl Drop for Starting {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
            let _ = std::fs::remove_file(&self.socket);
            let _ = std::fs::remove_file(&self.log);
        }
    }
}

impl Drop for QemuNode {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.socket);
        let _ = std::fs::remove_file(&self.log);
    }
}

impl ByteStream for QemuNode {
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        // A zero timeout means "block" to set_read_timeout: poll without blocking instead.
        if timeout.is_zero() {
            self.stream.set_nonblocking(true)?;
            let r = self.stream.read(buf);
            self.stream.set_nonblocking(false)?;
            return match r {
                Ok(0) => Err(ErrorKind::UnexpectedEof.into()),
                Ok(n) => Ok(n),
                Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(0),
                Err(e) => Err(e),
            };
        }
        self.stream.set_read_timeout(Some(timeout))?;
        match self.stream.read(buf) {
            Ok(0) => Err(ErrorKind::UnexpectedEof.into()),
            Ok(n) => Ok(n),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => Ok(0),
            Err(e) if e.kind() == ErrorKind::Interrupted => Ok(0),
            Err(e) => Err(e),
        }
    }

    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        Write::write_all(&mut self.stream, bytes)
    }

    fn peer(&mut self) -> Peer {
        match self.child.try_wait() {
            Ok(Some(_)) => Peer::Gone,
            Ok(None) => Peer::Alive,
            Err(_) => Peer::Unknown,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn why_gone(&mut self) -> String {
        // Give QEMU a moment to exit after closing the socket.
        let until = Instant::now() + Duration::from_millis(500);
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                _ if Instant::now() >= until => break None,
                _ => std::thread::sleep(Duration::from_millis(5)),
            }
        };
        let log = self.log();
        let tail: Vec<&str> = log.lines().rev().take(3).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        format!(
            " ({QEMU} {}; its output: {:?}; is {} the node firmware?)",
            status.map_or("still running".to_string(), |s| s.to_string()),
            tail.join(" | "),
            self.elf.display()
        )
    }

    fn name(&self) -> String {
        format!(
            "qemu mps2-an386 {} (UART0 on {})",
            self.elf.display(),
            self.socket.display()
        )
    }
}

/// Fault injection for tests: flips one bit of every `every`-th frame the plant receives
/// and of every `every`-th frame it sends (the first at frame `every / 2` of each way), as
/// a noisy line would.
pub struct BitFlipper<S: ByteStream> {
    inner: S,
    every: u64,
    rx_frames: u64,
    rx_at: usize,
    tx_frames: u64,
}

impl<S: ByteStream> BitFlipper<S> {
    /// Wraps `inner`; `every` at least 2.
    pub fn new(inner: S, every: u64) -> Self {
        BitFlipper {
            inner,
            every: every.max(2),
            rx_frames: 0,
            rx_at: 0,
            tx_frames: 0,
        }
    }

    fn hit(&self, frame: u64) -> bool {
        frame % self.every == self.every / 2
    }
}

/// One bit of `b` flipped, never making it the frame delimiter 0.
fn flip(b: u8) -> u8 {
    if b ^ 0x10 == 0 {
        b ^ 0x20
    } else {
        b ^ 0x10
    }
}

impl<S: ByteStream> ByteStream for BitFlipper<S> {
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        let n = self.inner.read_timeout(buf, timeout)?;
        for b in &mut buf[..n] {
            if *b == 0 {
                self.rx_frames += 1;
                self.rx_at = 0;
                continue;
            }
            self.rx_at += 1;
            // The fifth byte of the frame (a payload byte: every frame is longer).
            if self.rx_at == 5 && self.hit(self.rx_frames) {
                *b = flip(*b);
            }
        }
        Ok(n)
    }

    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.tx_frames += 1;
        if self.hit(self.tx_frames) && bytes.len() > 6 {
            let mut v = bytes.to_vec();
            v[5] = flip(v[5]);
            return self.inner.write_all(&v);
        }
        self.inner.write_all(bytes)
    }

    fn peer(&mut self) -> Peer {
        self.inner.peer()
    }

    fn pid(&self) -> u32 {
        self.inner.pid()
    }

    fn name(&self) -> String {
        format!(
            "{} (a bit flipped in every {}th frame each way)",
            self.inner.name(),
            self.every
        )
    }
}

/// A node on a serial device (a board on a USB-serial cable: `/dev/ttyACM0`, 8N1, no flow
/// control). A board that stops answering is stalled after the deadline; one unplugged
/// (the device gone) is died.
pub struct SerialDevice {
    port: Box<dyn serialport::SerialPort>,
    path: String,
    baud: u32,
    gone: bool,
}

impl SerialDevice {
    /// Opens `path` at `baud` (exclusively: a second plant on it is refused).
    pub fn open(path: &str, baud: u32) -> Result<Self, LinkError> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(READ_SLICE)
            .open()
            .map_err(|e| match e.kind {
                serialport::ErrorKind::NoDevice | serialport::ErrorKind::InvalidInput => {
                    LinkError::Invalid(format!("--link serial:{path}: {e}"))
                }
                serialport::ErrorKind::Io(k)
                    if k == ErrorKind::NotFound || k == ErrorKind::PermissionDenied =>
                {
                    LinkError::Invalid(format!("--link serial:{path}: {e}"))
                }
                _ => LinkError::Failed(format!("--link serial:{path}: {e}")),
            })?;
        // Bytes of an earlier session (a board that ran on) are not this run's.
        let _ = port.clear(serialport::ClearBuffer::All);
        Ok(SerialDevice {
            port,
            path: path.to_string(),
            baud,
            gone: false,
        })
    }
}

impl ByteStream for SerialDevice {
    fn read_timeout(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        // serialport reads at least 1 ms (a zero timeout blocks on some platforms).
        self.port
            .set_timeout(timeout.max(Duration::from_millis(1)))
            .map_err(std::io::Error::other)?;
        match self.port.read(buf) {
            Ok(0) => Ok(0),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => {
                self.gone = true;
                Err(std::io::Error::new(ErrorKind::UnexpectedEof, e))
            }
        }
    }

    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        let r = Write::write_all(&mut self.port, bytes).and_then(|()| self.port.flush());
        r.map_err(|e| {
            self.gone = true;
            std::io::Error::new(ErrorKind::UnexpectedEof, e)
        })
    }

    fn peer(&mut self) -> Peer {
        if self.gone || !Path::new(&self.path).exists() {
            Peer::Gone
        } else {
            Peer::Unknown
        }
    }

    fn pid(&self) -> u32 {
        0
    }

    fn name(&self) -> String {
        format!("serial {} at {} baud", self.path, self.baud)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::STATE_RUN;
    use controller::{ControllerKind, ParamSet};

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
