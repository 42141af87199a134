//! Puts the target's memory layout, as memory.x, where cortex-m-rt's link.x finds it:
//! memory-stm32f407.x with feature stm32f4, memory-mps2-an386.x (QEMU) otherwise. (Not
//! named memory.x in this directory: the linker would take that one first, whatever the
//! feature.)
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR"));
    // The board's memory with feature stm32f4, QEMU's mps2-an386 otherwise.
    let memory: &[u8] = if std::env::var_os("CARGO_FEATURE_STM32F4").is_some() {
        include_bytes!("memory-stm32f407.x")
    } else {
        include_bytes!("memory-mps2-an386.x")
    };
    std::fs::write(out.join("memory.x"), memory).expect("write memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory-mps2-an386.x");
    println!("cargo:rerun-if-changed=memory-stm32f407.x");
    println!("cargo:rerun-if-changed=build.rs");
}
