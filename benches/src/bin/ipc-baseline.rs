//! Raw iceoryx2 publish-subscribe round trip, the baseline for `plant hil`'s lockstep round
//! trip: the same pattern (publish, notify an event, the other process waits on its
//! listener or polls, answers the same way) with payloads of the bridge's message sizes,
//! but no controller and no plant. The echo side is this binary re-started as a child.
//!
//! `cargo run --release -p benches --bin ipc-baseline -- [ROUND_TRIPS] [--bridge]`
//!
//! With `--bridge` it then runs `plant hil` (lockstep, poll, the `paper` scenario; the
//! `plant` and `controller-node` binaries of the same build next to this one) and sets the
//! bridge's round trip against the raw one plus the controller step, in one run.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

type Ipc = ipc::Service;

/// The size of shm_bridge's StateMsg (88 bytes) and CommandMsg (120 bytes).
type Ping = [u64; 11];
type Pong = [u64; 15];

struct Side<
    Out: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    In: ZeroCopySend + Copy + std::fmt::Debug + 'static,
> {
    _node: Node<Ipc>,
    publisher: Publisher<Ipc, Out, ()>,
    subscriber: Subscriber<Ipc, In, ()>,
    notifier: Notifier<Ipc>,
    listener: Listener<Ipc>,
}

fn side<Out, In>(svc: &str, out: &str, inp: &str) -> Side<Out, In>
where
    Out: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    In: ZeroCopySend + Copy + std::fmt::Debug + 'static,
{
    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .expect("node");
    let name = |p: &str| ServiceName::new(&format!("mbd-ship-baseline/{svc}/{p}")).expect("name");
    let po = node
        .service_builder(&name(out))
        .publish_subscribe::<Out>()
        .enable_safe_overflow(true)
        .open_or_create()
        .expect("out");
    let pi = node
        .service_builder(&name(inp))
        .publish_subscribe::<In>()
        .enable_safe_overflow(true)
        .open_or_create()
        .expect("in");
    let eo = node
        .service_builder(&name(&format!("{out}-ready")))
        .event()
        .open_or_create()
        .expect("out event");
    let ei = node
        .service_builder(&name(&format!("{inp}-ready")))
        .event()
        .open_or_create()
        .expect("in event");
    Side {
        publisher: po.publisher_builder().create().expect("publisher"),
        subscriber: pi.subscriber_builder().create().expect("subscriber"),
        notifier: eo.notifier_builder().create().expect("notifier"),
        listener: ei.listener_builder().create().expect("listener"),
        _node: node,
    }
}

fn receive<Out, In>(s: &Side<Out, In>, poll: bool, deadline: Instant) -> Option<In>
where
    Out: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    In: ZeroCopySend + Copy + std::fmt::Debug + 'static,
{
    loop {
        if let Ok(Some(m)) = s.subscriber.receive() {
            return Some(*m);
        }
        let now = Instant::now();
        if now >= deadline {
            return None;
        }
        if poll {
            std::hint::spin_loop();
        } else {
            let _ = s.listener.timed_wait(|_| {}, deadline - now);
        }
    }
}

fn echo(svc: &str, poll: bool) {
    let s = side::<Pong, Ping>(svc, "pong", "ping");
    loop {
        let Some(p) = receive(&s, poll, Instant::now() + Duration::from_secs(5)) else {
            return;
        };
        if p[0] == u64::MAX {
            return;
        }
        let mut reply = [0u64; 15];
        reply[0] = p[0];
        s.publisher.send_copy(reply).expect("send");
        s.notifier.notify().expect("notify");
    }
}

fn measure(n: usize, poll: bool) -> Vec<u64> {
    let svc = format!("{}-{}", std::process::id(), if poll { "poll" } else { "event" });
    let s = side::<Ping, Pong>(&svc, "ping", "pong");
    let exe = std::env::current_exe().expect("exe");
    let mut child = std::process::Command::new(exe)
        .args(["--echo", &svc, if poll { "poll" } else { "event" }])
        .spawn()
        .expect("spawn echo");
    // Wait for the echo side to connect.
    let t0 = Instant::now();
    loop {
        let mut ping = [0u64; 11];
        ping[0] = u64::MAX - 1;
        s.publisher.send_copy(ping).expect("send");
        s.notifier.notify().expect("notify");
        if receive(&s, false, Instant::now() + Duration::from_millis(10)).is_some() {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "echo side did not connect"
        );
    }
    while s.subscriber.receive().ok().flatten().is_some() {}
    let mut rt = Vec::with_capacity(n);
    for k in 0..n as u64 {
        let mut ping = [0u64; 11];
        ping[0] = k;
        let sent = Instant::now();
        s.publisher.send_copy(ping).expect("send");
        s.notifier.notify().expect("notify");
        loop {
            let p = receive(&s, poll, Instant::now() + Duration::from_secs(1)).expect("echo answers");
            if p[0] == k {
                break;
            }
        }
        rt.push(sent.elapsed().as_nanos() as u64);
    }
    let mut stop = [0u64; 11];
    stop[0] = u64::MAX;
    let _ = s.publisher.send_copy(stop);
    let _ = s.notifier.notify();
    let _ = child.wait();
    rt
}

#[derive(clap::Parser)]
#[command(
    name = "ipc-baseline",
    about = "Raw iceoryx2 round trips between two processes with the bridge's message sizes (event and poll), optionally against plant hil's"
)]
struct Args {
    /// Ping-pongs per wait mode (1 to 100000000).
    #[arg(default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    round_trips: u64,
    /// Then run `plant hil` lockstep in poll mode on `paper` and compare its round trip.
    #[arg(long)]
    bridge: bool,
    /// Internal: the echo side (service, mode).
    #[arg(long, hide = true, num_args = 2)]
    echo: Option<Vec<String>>,
}

/// p50, p99 and max of sorted nanosecond samples, us.
fn percentiles(rt: &[u64]) -> (f64, f64, f64) {
    let at = |q: f64| rt[((rt.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    (at(0.5), at(0.99), at(1.0))
}

fn main() {
    let args = <Args as clap::Parser>::parse();
    if let Some(e) = &args.echo {
        echo(&e[0], e[1] == "poll");
        return;
    }
    let n = args.round_trips as usize;
    println!("raw iceoryx2 round trip, {n} ping-pongs between two processes (88-byte ping, 120-byte pong)");
    let mut raw_poll_p50 = 0.0;
    for poll in [false, true] {
        let mut rt = measure(n, poll);
        rt.sort_unstable();
        let (p50, p99, max) = percentiles(&rt);
        if poll {
            raw_poll_p50 = p50;
        }
        let total: u64 = rt.iter().sum();
        println!(
            "{:<6} p50 {:7.1} us  p99 {:7.1} us  max {:8.1} us  ({:.0} round trips/s)",
            if poll { "poll" } else { "event" },
            p50,
            p99,
            max,
            n as f64 / (total as f64 / 1e9)
        );
    }
    if args.bridge {
        if let Err(e) = bridge(raw_poll_p50) {
            eprintln!("ipc-baseline: --bridge: {e}");
            std::process::exit(1);
        }
    }
}

/// `plant hil` in lockstep and poll mode right after the raw measurement: its round trip
/// p50 against the raw p50 plus the controller's mean step (what the bridge adds on top).
fn bridge(raw_poll_p50: f64) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let plant = exe.with_file_name("plant");
    let out = std::env::temp_dir().join(format!("ipc-baseline-bridge-{}", std::process::id()));
    let o = std::process::Command::new(&plant)
        .args([
            "hil",
            "--scenario",
            "paper",
            "--controller",
            "mbd",
            "--mode",
            "lockstep",
        ])
        .args(["--spawn-controller", "--wait", "poll", "--out"])
        .arg(&out)
        .output()
        .map_err(|e| {
            format!(
                "{}: {e} (build it: cargo build --release -p plant -p shm-bridge)",
                plant.display()
            )
        })?;
    if !o.status.success() {
        return Err(String::from_utf8_lossy(&o.stderr).into_owned());
    }
    let text = std::fs::read_to_string(out.join("summary.json")).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_dir_all(&out);
    let s: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let ipc = &s["ipc"];
    let p50 = ipc["round_trip_ns"]["p50"].as_f64().unwrap_or(0.0) / 1e3;
    let step = ipc["controller_step_ns_mean"].as_f64().unwrap_or(0.0) / 1e3;
    println!(
        "bridge poll (plant hil lockstep, paper, 4000 ticks): p50 {p50:.2} us; raw p50 {raw_poll_p50:.2} us + controller step {step:.2} us = {:.2} us; the bridge adds {:.2} us",
        raw_poll_p50 + step,
        p50 - raw_poll_p50 - step
    );
    Ok(())
}
