//! The QEMU supervisor: the node firmware under qemu-system-arm's mps2-an386, its UART on a
//! unix socket ([`QemuNode`]), started, watched and always stopped by the plant.

use super::stream::{failed, ByteStream};
use crate::link::{LinkError, Peer};
use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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
    /// How it was started, for a restart.
    timeout: Duration,
    realtime: bool,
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
            timeout,
            realtime,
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

    /// QEMU killed (SIGKILL: the board's power cut, nothing of its RAM kept) and a fresh one
    /// started on the same firmware with the same clock, the stream then going to its UART.
    fn restart(&mut self) -> Result<bool, LinkError> {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // The old one's socket and log go with it (its drop).
        *self = QemuNode::start(&self.elf, self.timeout, self.realtime)?;
        Ok(true)
    }

    fn name(&self) -> String {
        format!(
            "qemu mps2-an386 {} (UART0 on {})",
            self.elf.display(),
            self.socket.display()
        )
    }
}
