//! The fault injector of the tests: bits flipped in the frames of a byte stream.

use super::stream::ByteStream;
use crate::link::{LinkError, Peer};
use std::time::Duration;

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
                // The 0x00 before a frame ends an empty one: not a frame.
                self.rx_frames += u64::from(self.rx_at > 0);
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

    fn line_time(&self, bytes: usize) -> Duration {
        self.inner.line_time(bytes)
    }

    fn restart(&mut self) -> Result<bool, LinkError> {
        self.inner.restart()
    }

    fn name(&self) -> String {
        format!(
            "{} (a bit flipped in every {}th frame each way)",
            self.inner.name(),
            self.every
        )
    }
}
