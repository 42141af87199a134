//! Pseudo-terminals for the serial-link tests: what a board on a USB-serial cable looks like
//! to `plant hil --link serial:PATH` ([`Pty`]), a fake board behind one ([`Board`]), and a
//! seeded proxy that flips bits in the frames between the plant and a node ([`Proxy`]).

use rustix::event::{poll, PollFd, PollFlags};
use rustix::fs::{Mode, OFlags};
use rustix::pty::OpenptFlags;
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::OwnedFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use wire::{Decoder, FrameError, Message, MAX_FRAME, STATE_END};

/// How long a read waits before the stop flag is looked at again.
const POLL: Duration = Duration::from_millis(20);

/// Raw mode (no echo, no line editing, no XON/XOFF, no CR/LF translation) on a terminal:
/// every byte passes as it is.
fn make_raw(fd: &OwnedFd) {
    let mut t = rustix::termios::tcgetattr(fd).expect("tcgetattr");
    t.make_raw();
    rustix::termios::tcsetattr(fd, rustix::termios::OptionalActions::Now, &t).expect("tcsetattr");
}

/// A terminal device opened read-write in raw mode (another program's pty, as QEMU's).
pub fn open_raw(path: &str) -> File {
    let fd = rustix::fs::open(
        path,
        OFlags::RDWR | OFlags::NOCTTY | OFlags::CLOEXEC,
        Mode::empty(),
    )
    .unwrap_or_else(|e| panic!("open {path}: {e}"));
    make_raw(&fd);
    File::from(fd)
}

/// A new pseudo-terminal: the plant opens [`Pty::path`] (the slave) as its serial device,
/// the test holds the master. The slave stays open here too, in raw mode, so that its
/// settings hold from the start and the master reads no EIO when the plant closes it.
pub struct Pty {
    pub master: File,
    pub path: String,
    _slave: OwnedFd,
}

impl Pty {
    pub fn open() -> Pty {
        let master = rustix::pty::openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY | OpenptFlags::CLOEXEC)
            .expect("openpt");
        rustix::pty::grantpt(&master).expect("grantpt");
        rustix::pty::unlockpt(&master).expect("unlockpt");
        let path = rustix::pty::ptsname(&master, Vec::new())
            .expect("ptsname")
            .into_string()
            .expect("an ASCII pty name");
        let slave = rustix::fs::open(
            &path,
            OFlags::RDWR | OFlags::NOCTTY | OFlags::CLOEXEC,
            Mode::empty(),
        )
        .expect("open the pty's slave");
        make_raw(&slave);
        Pty {
            master: File::from(master),
            path,
            _slave: slave,
        }
    }
}

/// Reads what is there within [`POLL`]: 0 when nothing came.
fn read_some(f: &mut File, buf: &mut [u8]) -> std::io::Result<usize> {
    let ready = {
        let mut fds = [PollFd::new(&*f, PollFlags::IN)];
        let t = rustix::time::Timespec {
            tv_sec: 0,
            tv_nsec: POLL.as_nanos() as i64,
        };
        poll(&mut fds, Some(&t))?
    };
    if ready == 0 {
        return Ok(0);
    }
    f.read(buf)
}

/// A frame of the wire protocol, closing zero included.
pub fn frame(m: &Message) -> Vec<u8> {
    let mut buf = vec![0u8; MAX_FRAME];
    wire::encode(m, &mut buf).expect("a frame fits").to_vec()
}

/// A fake board behind a pty: a thread that reads the plant's frames and writes what
/// `answer` returns for each (a whole frame, or a broken one as `Err`, gets its call), and
/// what `idle` returns whenever nothing came within `POLL` or after each answer (a
/// flood). It ends when dropped.
pub struct Board {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    pub path: String,
}

impl Board {
    pub fn start(
        answer: impl FnMut(Result<Message, FrameError>) -> Vec<u8> + Send + 'static,
        idle: impl FnMut() -> Vec<u8> + Send + 'static,
    ) -> Board {
        Board::busy(answer, idle, Duration::ZERO)
    }

    /// A board that is busy for `pause` after each look at the line (it reads slower than
    /// the plant may write).
    pub fn busy(
        mut answer: impl FnMut(Result<Message, FrameError>) -> Vec<u8> + Send + 'static,
        mut idle: impl FnMut() -> Vec<u8> + Send + 'static,
        pause: Duration,
    ) -> Board {
        let pty = Pty::open();
        let path = pty.path.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let Pty {
                mut master, _slave, ..
            } = pty;
            // Writes never block (a plant that stopped reading, or is gone, must not keep
            // the board from reading or from ending): what the pty does not take waits, and
            // the flood pauses while anything waits.
            if let Ok(flags) = rustix::fs::fcntl_getfl(&master) {
                let _ = rustix::fs::fcntl_setfl(&master, flags | OFlags::NONBLOCK);
            }
            let mut decoder = Decoder::<MAX_FRAME>::new();
            let mut buf = [0u8; 4096];
            let mut backlog: Vec<u8> = Vec::new();
            while !flag.load(Ordering::Relaxed) {
                let n = read_some(&mut master, &mut buf).unwrap_or_default();
                for &b in &buf[..n] {
                    if let Some(m) = decoder.feed(b) {
                        backlog.extend(answer(m));
                    }
                }
                if backlog.is_empty() {
                    backlog = idle();
                }
                match master.write(&backlog) {
                    Ok(k) => {
                        backlog.drain(..k);
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(1)),
                }
                std::thread::sleep(pause);
            }
        });
        Board {
            stop,
            thread: Some(thread),
            path,
        }
    }
}

impl Drop for Board {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// splitmix64: the proxy's seeded draws (a run's flips are its seed's).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// What one direction of the proxy did and what its receiver saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Way {
    /// Frames from the sender (each with its closing zero).
    pub frames: u64,
    /// Of those, the NAKs.
    pub naks_sent: u64,
    /// Frames with one bit flipped.
    pub flipped: u64,
    /// Of those, flips of the closing zero (the frame runs into the next one).
    pub delimiters_hit: u64,
    /// What a decoder of the bytes as forwarded sees: broken frames...
    pub broken: u64,
    /// ...and whole NAKs.
    pub naks_received: u64,
}

/// The bit flips of one direction: a frame at a time, with probability `p` one bit of it
/// (its closing zero included) flipped; never the end of a run (the node's log line of its
/// counts comes with it).
struct Flipper {
    p: f64,
    rng: Rng,
    pending: Vec<u8>,
    seen: Decoder<MAX_FRAME>,
    way: Way,
}

impl Flipper {
    /// Takes the sender's bytes and returns the bytes to forward (whole frames, and the
    /// zeros between them).
    fn pass(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        for &b in bytes {
            if b != 0 {
                self.pending.push(b);
                continue;
            }
            if self.pending.is_empty() {
                out.push(0);
                continue;
            }
            let mut f = std::mem::take(&mut self.pending);
            f.push(0);
            self.way.frames += 1;
            let mut copy = f[..f.len() - 1].to_vec();
            let msg = wire::decode_frame(&mut copy).ok();
            self.way.naks_sent += u64::from(matches!(msg, Some(Message::Nak)));
            let end = matches!(msg, Some(Message::State(s)) if s.status == STATE_END);
            if !end && self.rng.unit() < self.p {
                let i = (self.rng.next() % f.len() as u64) as usize;
                let bit = self.rng.next() % 8;
                f[i] ^= 1 << bit;
                self.way.flipped += 1;
                self.way.delimiters_hit += u64::from(i == f.len() - 1);
            }
            out.extend_from_slice(&f);
        }
        for &b in &out {
            match self.seen.feed(b) {
                Some(Ok(Message::Nak)) => self.way.naks_received += 1,
                Some(Err(_)) => self.way.broken += 1,
                _ => {}
            }
        }
        out
    }
}

/// A proxy between a plant (on [`Proxy::path`], a pty of its own) and a node's serial
/// device (`node`, opened raw), flipping a bit in a share of the frames of each direction,
/// seeded: `to_node` of the plant's frames (resends too), `to_plant` of the node's.
pub struct Proxy {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    ways: Arc<Mutex<[Way; 2]>>,
    pub path: String,
}

impl Proxy {
    pub fn start(node: &str, seed: u64, to_node: f64, to_plant: f64) -> Proxy {
        let pty = Pty::open();
        let path = pty.path.clone();
        let node = open_raw(node);
        let stop = Arc::new(AtomicBool::new(false));
        let ways = Arc::new(Mutex::new([Way::default(); 2]));
        let Pty { master, _slave, .. } = pty;
        let slave = Arc::new(_slave);
        let mut threads = Vec::new();
        let ends = [
            (master.try_clone().unwrap(), node.try_clone().unwrap(), to_node),
            (node, master, to_plant),
        ];
        for (i, (mut from, mut to, p)) in ends.into_iter().enumerate() {
            let (stop, ways, slave) = (stop.clone(), ways.clone(), slave.clone());
            threads.push(std::thread::spawn(move || {
                let _keep = slave;
                let mut flipper = Flipper {
                    p,
                    rng: Rng(seed.wrapping_mul(2).wrapping_add(i as u64)),
                    pending: Vec::new(),
                    seen: Decoder::new(),
                    way: Way::default(),
                };
                let mut buf = [0u8; 4096];
                while !stop.load(Ordering::Relaxed) {
                    let n = read_some(&mut from, &mut buf).unwrap_or(0);
                    if n == 0 {
                        continue;
                    }
                    let out = flipper.pass(&buf[..n]);
                    if let Err(e) = to.write_all(&out) {
                        eprintln!("proxy: way {i} ends: {e}");
                        break;
                    }
                    ways.lock().unwrap()[i] = flipper.way;
                }
            }));
        }
        Proxy {
            stop,
            threads,
            ways,
            path,
        }
    }

    /// Plant to node, and node to plant, so far.
    pub fn ways(&self) -> [Way; 2] {
        *self.ways.lock().unwrap()
    }

    /// Stops the proxy: what each way did.
    pub fn stop(mut self) -> [Way; 2] {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        self.ways()
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
