//! The byte stream a node is reached over, and a serial device as one.

use crate::link::{LinkError, Peer};
use std::io::{ErrorKind, Write};
use std::path::Path;
use std::time::Duration;

/// The longest a read waits before the stop flag and the deadline are looked at again.
pub(crate) const READ_SLICE: Duration = Duration::from_millis(20);

/// A link error from an I/O error, naming what failed.
pub(crate) fn failed(what: &str, e: std::io::Error) -> LinkError {
    LinkError::Failed(format!("{what}: {e}"))
}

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
    /// How long `bytes` bytes take on the line (0 where it has no baud rate: a socket).
    fn line_time(&self, _bytes: usize) -> Duration {
        Duration::ZERO
    }
    /// A node `kill` fault: the node behind the stream killed and started again, as a
    /// supervisor would, the stream then going to the new one. Whether it could be: QEMU can
    /// (a fresh QEMU on the same firmware), a board on a serial line cannot.
    fn restart(&mut self) -> Result<bool, LinkError> {
        Ok(false)
    }
}

/// How long a state may go without an answer before the plant sends it again, beyond the
/// time the frames take on the line: a node's tick and the scheduling of a loaded machine.
/// A frame the line lost whole (or its closing zero) costs this, not a tick; a resend that
/// was not needed costs the node a repeated answer (a duplicate the plant counts).
pub const RESEND_AFTER: Duration = Duration::from_millis(50);

/// How long a write may wait for the device to take it, beyond the frame's line time.
const WRITE_TIMEOUT: Duration = Duration::from_millis(100);

/// Whether an I/O error means the other end went away.
pub(crate) fn is_gone(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::UnexpectedEof | ErrorKind::BrokenPipe | ErrorKind::ConnectionReset
    )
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
    /// Opens `path` at `baud` (exclusively: a second plant on it is refused). A path that is
    /// not a terminal (/dev/null, a directory, a FIFO, a regular file) is a bad argument.
    pub fn open(path: &str, baud: u32) -> Result<Self, LinkError> {
        not_a_terminal(path).map_or(Ok(()), |why| {
            Err(LinkError::Invalid(format!(
                "--link serial:{path}: {why}, not a serial device (a terminal)"
            )))
        })?;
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

/// Why `path` is not a terminal, if it exists and is not one (a missing path is the
/// serial port's own error). Opened without blocking (a FIFO) and without becoming the
/// controlling terminal, and closed again.
fn not_a_terminal(path: &str) -> Option<String> {
    use rustix::fs::{FileType, Mode, OFlags};
    let meta = std::fs::metadata(path).ok()?;
    let kind = FileType::from_raw_mode(std::os::unix::fs::MetadataExt::mode(&meta));
    let what = match kind {
        FileType::CharacterDevice => None,
        FileType::Directory => Some("a directory"),
        FileType::Fifo => Some("a FIFO"),
        FileType::RegularFile => Some("a regular file"),
        FileType::Socket => Some("a socket"),
        FileType::BlockDevice => Some("a block device"),
        _ => Some("not a device"),
    };
    if let Some(w) = what {
        return Some(w.into());
    }
    let fd = rustix::fs::open(
        path,
        OFlags::RDWR | OFlags::NOCTTY | OFlags::NONBLOCK | OFlags::CLOEXEC,
        Mode::empty(),
    )
    .ok()?;
    (!rustix::termios::isatty(&fd)).then(|| "a character device that is not a terminal".into())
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
        // The read's timeout (1 ms at least) is the write's too in serialport: a board that
        // floods and reads slowly made a write wait longer than that, which was taken for
        // the device gone (`died` at tick 0). A write not taken in time is a lost frame.
        self.port
            .set_timeout(WRITE_TIMEOUT + 2 * self.line_time(bytes.len()))
            .map_err(std::io::Error::other)?;
        let r = Write::write_all(&mut self.port, bytes).and_then(|()| self.port.flush());
        r.map_err(|e| match e.kind() {
            ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted => {
                std::io::Error::new(ErrorKind::TimedOut, e)
            }
            _ => {
                self.gone = true;
                std::io::Error::new(ErrorKind::UnexpectedEof, e)
            }
        })
    }

    fn line_time(&self, bytes: usize) -> Duration {
        // 8N1: ten bits a byte.
        Duration::from_secs_f64(bytes as f64 * 10.0 / f64::from(self.baud.max(1)))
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
