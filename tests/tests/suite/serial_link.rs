//! `plant hil --link serial:PATH` against fake boards on pseudo-terminals (tests::pty): no
//! QEMU needed. A board that floods the line is a stall or counted noise, never `died`; a
//! path that is not a terminal is a bad argument; a READY of another run is named.

use std::process::Output;
use std::time::Duration;
use tests::hil::{short_scenario, summary, text};
use tests::pty::{frame, Board};
use tests::{plant_bin, scratch};
use wire::{Command, Message};

/// `plant hil --link serial:PATH --mode lockstep` on a 5 s paper scenario into `dir/out`.
fn hil_serial(dir: &std::path::Path, path: &str, extra: &[&str]) -> Output {
    let sc = short_scenario(dir, 5.0);
    std::process::Command::new(plant_bin())
        .args(["hil", "--link", &format!("serial:{path}"), "--mode", "lockstep"])
        .arg("--scenario")
        .arg(&sc)
        .args(["--controller", "mbd", "--out"])
        .arg(dir.join("out"))
        .args(extra)
        .output()
        .expect("run plant")
}

/// A board's answer to the plant's configuration: its READY (the protocol's handshake).
fn ready(m: Result<Message, wire::FrameError>) -> Vec<u8> {
    match m {
        Ok(Message::Config(c)) => frame(&Message::Command(Command::ready(c.run_id, 32))),
        _ => Vec::new(),
    }
}

/// 8 KiB of garbage: bytes that are no frame, a zero now and then (a broken frame each).
fn garbage() -> Vec<u8> {
    (0..8192u32)
        .map(|i| if i % 97 == 96 { 0 } else { (i % 251 + 1) as u8 })
        .collect()
}

/// A board that floods the line, with garbage or with NAKs, after its handshake or from
/// the start (was: `died` at tick 0 to 101, exit 1, or "gone before the node's handshake"
/// after 0.0 s: serialport's 1 ms write timeout, the read's, was taken for the device gone,
/// and every broken frame and NAK got a resend of its own, so the plant's writes outran a
/// board that reads between its floods). The node is there: after the handshake a
/// lockstep run without commands is `stalled`, and without a handshake no node connected.
#[test]
fn a_board_flooding_the_line_is_stalled_or_not_connected_never_died() {
    let naks = || {
        let nak = frame(&Message::Nak);
        nak.repeat(8192 / nak.len())
    };
    for (name, flood) in [("garbage", garbage as fn() -> Vec<u8>), ("naks", naks)] {
        let dir = scratch(&format!("serial-flood-{name}"));
        // Busy 50 ms between its looks at the line: it reads slower than the plant writes.
        let board = Board::busy(ready, flood, Duration::from_millis(50));
        let o = hil_serial(&dir, &board.path, &["--deadline-ms", "500"]);
        assert_eq!(o.status.code(), Some(1), "{name}: {}", text(&o));
        let s = summary(&dir.join("out"));
        let faults = s["ipc"]["faults"].as_array().unwrap();
        assert_eq!(faults.len(), 1, "{name}: {}", s["ipc"]);
        assert_eq!(faults[0]["kind"], "stalled", "{name}: {}", s["ipc"]);
        let frames = &s["ipc"]["frames"];
        let received = frames["dropped"].as_u64().unwrap() + frames["naks"].as_u64().unwrap();
        assert!(received > 100, "{name}: the flood was counted: {frames}");
        assert!(
            frames["resent"].as_u64().unwrap() < received,
            "{name}: resends coalesced: {frames}"
        );
        drop(board);
        // The same flood from the start: no handshake, no node; not a gone device.
        let dir = scratch(&format!("serial-flood-{name}-handshake"));
        let board = Board::busy(|_| Vec::new(), flood, Duration::from_millis(50));
        let o = hil_serial(&dir, &board.path, &["--connect-timeout", "1"]);
        assert_eq!(o.status.code(), Some(1), "{name}: {}", text(&o));
        let said = text(&o);
        assert!(said.contains("no controller node connected"), "{name}: {said}");
        assert!(!said.contains("gone"), "{name}: {said}");
    }
}

/// `--link serial:` on a path that is not a terminal is a bad argument (was: exit 1, with
/// nothing written): exit 2, naming the option and what the path is.
#[test]
fn a_serial_path_that_is_not_a_terminal_is_a_usage_error_naming_the_option() {
    let dir = scratch("serial-not-a-tty");
    let file = dir.join("regular");
    std::fs::write(&file, b"not a board").unwrap();
    let fifo = dir.join("fifo");
    let _ = std::fs::remove_file(&fifo);
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success(), "mkfifo");
    for (path, what) in [
        ("/dev/null", "not a terminal"),
        ("/dev/zero", "not a terminal"),
        (dir.to_str().unwrap(), "a directory"),
        (fifo.to_str().unwrap(), "a FIFO"),
        (file.to_str().unwrap(), "a regular file"),
    ] {
        let o = hil_serial(&dir, path, &[]);
        assert_eq!(o.status.code(), Some(2), "{path}: {}", text(&o));
        let said = String::from_utf8_lossy(&o.stderr);
        assert!(said.contains(&format!("--link serial:{path}")), "{path}: {said}");
        assert!(said.contains(what), "{path}: {said}");
    }
}

/// A node that answers with the READY of another run (was: ignored silently, and after the
/// connect timeout "no controller node connected"): counted, and the error says that a node
/// of another run answered, naming its run.
#[test]
fn a_ready_of_another_run_is_named_when_no_node_connects() {
    let dir = scratch("serial-other-run");
    let board = Board::start(
        |m| match m {
            Ok(Message::Config(c)) => frame(&Message::Command(Command::ready(c.run_id ^ 1, 32))),
            _ => Vec::new(),
        },
        Vec::new,
    );
    let o = hil_serial(&dir, &board.path, &["--connect-timeout", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(said.contains("no controller node connected"), "{said}");
    assert!(said.contains("a node of another run answered"), "{said}");
}
