//! A static bound of a Cortex-M firmware's stack from its ELF (the analysis:
//! `benches::stack`; docs/microcontroller.md):
//!
//! ```text
//! cargo run --release -p benches --bin stack-bound -- controller/firmware/target/thumbv7em-none-eabihf/release/node
//! ```
//!
//! Prints the bound from the reset handler (with the deepest exception on top), the deepest
//! path with each function's frame, the indirect call sites on the way and how their targets
//! were taken, and the largest frames. `--max BYTES` fails (exit 1) over it; a bound that
//! cannot be given (a cycle without `--cycle-depth`, a frame the decoder cannot size) is
//! exit 2. `--compare-stack-sizes` checks the decoded frames against the compiler's
//! `.stack_sizes` (an image built with `-Z emit-stack-sizes`: a nightly rustc, or the
//! stable one under `RUSTC_BOOTSTRAP=1`): exit 1 if
//! one is smaller than the compiler's.

use benches::stack::{Analysis, Elf, EXCEPTION_FRAME};
use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
#[command(about = "Static stack bound of a Cortex-M (Thumb-2) ELF")]
struct Args {
    /// The ELF (with its symbol table).
    elf: std::path::PathBuf,
    /// Fail (exit 1) if the bound exceeds this many bytes.
    #[arg(long)]
    max: Option<u32>,
    /// Bound from this function (a symbol's demangled path, or a prefix of it) instead of
    /// the reset handler; no exception is added.
    #[arg(long)]
    root: Option<String>,
    /// Go round each cycle of the call graph at most this often (the bound is then
    /// conditional on that); without it a cycle refuses the bound.
    #[arg(long)]
    cycle_depth: Option<u32>,
    /// Compare the decoded frames with the compiler's .stack_sizes.
    #[arg(long)]
    compare_stack_sizes: bool,
    /// List the functions whose address the image holds (the indirect calls' targets).
    #[arg(long)]
    list_address_taken: bool,
    /// Take the functions whose name starts with this as leaves of no stack (repeatable):
    /// a bound without what they do, stated in the output.
    #[arg(long)]
    exclude: Vec<String>,
    /// List the functions with indirect call sites reachable from the root.
    #[arg(long)]
    list_indirect: bool,
    /// How many of the largest frames to list.
    #[arg(long, default_value_t = 8)]
    top: usize,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let data = match std::fs::read(&args.elf) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("stack-bound: {}: {e}", args.elf.display());
            return ExitCode::from(2);
        }
    };
    let elf = match Elf::parse(data) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("stack-bound: {}: {e}", args.elf.display());
            return ExitCode::from(2);
        }
    };
    let mut an = match Analysis::of(&elf) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("stack-bound: {e}");
            return ExitCode::from(2);
        }
    };
    if args.compare_stack_sizes {
        let sizes = elf.stack_sizes();
        if sizes.is_empty() {
            eprintln!(
                "stack-bound: {} has no .stack_sizes (build it with RUSTFLAGS=\"-C link-arg=-Tlink.x -Z emit-stack-sizes\" and RUSTC_BOOTSTRAP=1)",
                args.elf.display()
            );
            return ExitCode::from(2);
        }
        let (mut same, mut more, mut less) = (0, 0, Vec::new());
        for (addr, llvm) in &sizes {
            let Some(f) = an.functions.get(addr) else { continue };
            match f.frame {
                Ok(d) if d == *llvm => same += 1,
                Ok(d) if d > *llvm => more += 1,
                Ok(d) => less.push(format!("{}: decoded {d} B, compiler {llvm} B", f.name)),
                Err(_) => {}
            }
        }
        println!(
            "frames against .stack_sizes: {} functions, {same} equal, {more} decoded larger (extra pushes after the prologue), {} smaller",
            same + more + less.len(),
            less.len()
        );
        for l in &less {
            println!("  smaller: {l}");
        }
        if !less.is_empty() {
            return ExitCode::from(1);
        }
    }
    let excluded = an.cut(&args.exclude);
    if !args.exclude.is_empty() {
        println!(
            "excluded (leaves of no stack, their callees not followed): {} functions matching {}",
            excluded.len(),
            args.exclude.join(", ")
        );
    }
    if args.list_address_taken {
        for a in &an.address_taken {
            println!("address taken: {a:#010x} {}", an.name(*a));
        }
    }
    let root = match &args.root {
        None => None,
        Some(name) => match an.functions.values().find(|f| f.name.starts_with(name.as_str())) {
            Some(f) => Some(f.addr),
            None => {
                eprintln!("stack-bound: no function `{name}`");
                return ExitCode::from(2);
            }
        },
    };
    if args.list_indirect {
        for a in an.reachable(root.unwrap_or(an.reset)) {
            if let Some(f) = an.functions.get(&a) {
                if !f.indirect.is_empty() {
                    println!("indirect: {} site(s) in {}", f.indirect.len(), f.name);
                }
            }
        }
    }
    let bound = match an.bound(root, args.cycle_depth) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("stack-bound: no bound: {e}");
            return ExitCode::from(2);
        }
    };
    let root_name = root.map_or_else(|| an.name(an.reset), |r| an.name(r));
    let exception = if root.is_none() { bound.exception } else { 0 };
    let bytes = bound.bytes - (bound.exception - exception);
    println!("stack bound: {bytes} B from {root_name}");
    if root.is_none() {
        println!(
            "  of which the deepest exception: {} B (its handler {} B and the hardware frame with the FPU's state {EXCEPTION_FRAME} B)",
            exception,
            exception - EXCEPTION_FRAME
        );
    }
    println!(
        "  indirect call sites on the way: {} (each taken to call any of the {} functions whose address the image holds)",
        bound.indirect_sites,
        an.address_taken.len()
    );
    if !bound.cycles.is_empty() {
        println!(
            "  conditional: {} cycle(s) gone round at most {} time(s) each:",
            bound.cycles.len(),
            args.cycle_depth.unwrap_or(1)
        );
        for c in &bound.cycles {
            println!("    {}", c.join(" -> "));
        }
    }
    println!("deepest path:");
    let mut depth = 0;
    for (name, frame) in &bound.path {
        depth += frame;
        println!("  {frame:>6} B {depth:>6} B  {name}");
    }
    let mut frames: Vec<(u32, &str)> = an
        .functions
        .values()
        .filter_map(|f| f.frame.as_ref().ok().map(|b| (*b, f.name.as_str())))
        .collect();
    frames.sort_unstable_by_key(|f| std::cmp::Reverse(f.0));
    println!("largest frames:");
    for (b, name) in frames.iter().take(args.top) {
        println!("  {b:>6} B  {name}");
    }
    if let Some(max) = args.max {
        if bytes > max {
            eprintln!("stack-bound: {bytes} B exceeds {max} B");
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}
