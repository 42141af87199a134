//! The firmware node's stack, bounded statically from its ELF (`benches::stack`, the
//! `stack-bound` binary; docs/microcontroller.md): the tick (a state in, the controller's step, the
//! command out) within 8 KiB with the panic handler's report and an exception on top, and
//! the decoder's frames equal to the compiler's own (`.stack_sizes`, `-Z emit-stack-sizes`).
//! Needs the thumbv7em-none-eabihf target; without it each says on one line that it skipped
//! (a failure under `CI=true`).

use benches::stack::{Analysis, Elf};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The tick's root in the node image (`#[inline(never)]` in firmware/src/node.rs).
const TICK: &str = "firmware::node::Node<U,M>::answer";
/// The formatting's nesting the bound allows (see the report): Arguments within Arguments
/// once, as the panic handler's `{}` of the panic's message has it.
const FORMAT_DEPTH: u32 = 2;
/// The limit (issue 25).
const LIMIT: u32 = 8 * 1024;

fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../controller/firmware")
}

/// Builds the node firmware (release) with `cargo` and returns its ELF.
fn build_node(mut cargo: Command, target_dir: Option<PathBuf>) -> PathBuf {
    cargo
        .args(["build", "--release", "--quiet", "--bin", "node"])
        .current_dir(firmware_dir());
    match &target_dir {
        Some(d) => cargo.env("CARGO_TARGET_DIR", d),
        None => cargo.env_remove("CARGO_TARGET_DIR"),
    };
    let st = cargo.status().expect("cargo build the node firmware");
    assert!(st.success(), "the node firmware builds");
    target_dir
        .unwrap_or_else(|| firmware_dir().join("target"))
        .join("thumbv7em-none-eabihf/release/node")
}

fn analysis(elf: &Path) -> (Elf, Analysis) {
    let e = Elf::parse(std::fs::read(elf).expect("read the ELF")).expect("an ELF");
    let a = Analysis::of(&e).expect("the analysis");
    (e, a)
}

#[test]
fn the_node_tick_stack_is_bounded_within_8_kib() {
    if !tests::can_run(
        "stack bound of the node",
        tests::target_missing("thumbv7em-none-eabihf"),
    ) {
        return;
    }
    let cargo = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    let elf = build_node(cargo, None);
    let (_, an) = analysis(&elf);
    let tick = an
        .functions
        .values()
        .find(|f| f.name == TICK)
        .map(|f| f.addr)
        .expect("the tick is a function of the image");
    let b = an
        .bound(Some(tick), Some(FORMAT_DEPTH))
        .expect("a bound of the tick");
    eprintln!(
        "stack bound of the tick: {} B (of which an exception {} B; {} indirect call sites; path {:?})",
        b.bytes, b.exception, b.indirect_sites, b.path
    );
    // The tick makes no indirect call (the log facade is compiled out, feature `quiet`):
    // the bound needs no over-approximated targets but in the panic handler's formatting.
    assert_eq!(b.indirect_sites, 0, "indirect calls on the tick");
    assert!(
        b.bytes <= LIMIT,
        "the tick's stack bound {} B exceeds {LIMIT} B",
        b.bytes
    );
    // The whole image from reset: the configuration builds the controller by value
    // (docs/microcontroller.md), far beyond the tick; it is reported, and must at least contain it.
    let whole = an.bound(None, Some(FORMAT_DEPTH)).expect("a bound from reset");
    eprintln!(
        "stack bound from reset: {} B (path {:?})",
        whole.bytes, whole.path
    );
    assert!(whole.bytes >= b.bytes);
}

/// The frames the decoder reads off the code are the compiler's own: the node built with
/// `-Z emit-stack-sizes` (the same sources, the same rustc as the image the first test
/// bounds, so the same code) carries LLVM's frame size of every function it compiled, and
/// none is larger than the decoder's (a smaller one would make the bound unsafe).
///
/// `-Z` flags are for nightly compilers; `RUSTC_BOOTSTRAP=1` lets the pinned stable rustc take
/// this one, for this check only, in a target directory of its own. A nightly is not used: the
/// registry's nightlies of the last months ship no thumbv7em-none-eabihf rust-std, and a second
/// compiler would compare the decoder against another binary.
#[test]
fn decoded_frames_are_the_compilers_stack_sizes() {
    if !tests::can_run(
        "stack sizes against the compiler's",
        tests::target_missing("thumbv7em-none-eabihf"),
    ) {
        return;
    }
    let mut cargo = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cargo
        .env("RUSTC_BOOTSTRAP", "1")
        // The config's rustflags are replaced by RUSTFLAGS: link.x again.
        .env("RUSTFLAGS", "-C link-arg=-Tlink.x -Z emit-stack-sizes");
    let elf = build_node(cargo, Some(firmware_dir().join("target/stack-sizes")));
    let (e, an) = analysis(&elf);
    let sizes = e.stack_sizes();
    let (mut equal, mut larger) = (0, 0);
    for (addr, llvm) in &sizes {
        let Some(f) = an.functions.get(addr) else {
            continue;
        };
        let decoded = f.frame.clone().unwrap_or_else(|why| panic!("{}: {why}", f.name));
        assert!(
            decoded >= *llvm,
            "{}: decoded {decoded} B, the compiler's {llvm} B",
            f.name
        );
        if decoded == *llvm {
            equal += 1;
        } else {
            larger += 1;
        }
    }
    eprintln!(
        "frames: {} of the image's {} functions carry the compiler's figure: {equal} equal, {larger} decoded larger",
        equal + larger,
        an.functions.len()
    );
    assert!(
        equal + larger >= 50,
        "too few functions compared ({})",
        equal + larger
    );
}
