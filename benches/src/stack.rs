//! A static bound of a Cortex-M (Thumb-2) firmware's stack, from its ELF alone: the frame of
//! every function from its own code, the call graph from its branches, the deepest path from
//! the reset handler, plus the deepest exception on top of it (`stack-bound`, docs/microcontroller.md).
//!
//! - **Frames.** Every instruction of a function that lowers SP is summed: `push` (16 and
//!   32 bit), `str rt, [sp, #-n]!`, `vpush`, `sub sp, #imm` (the 16-bit form, `sub.w` with a
//!   modified immediate, `subw`) and `sub sp, rm` with rm loaded by `movw`/`movt` in the same
//!   function. The sum over all of them is at least the depth on any path through the
//!   function (the code the compiler emits lowers SP in its prologue and nowhere in a loop);
//!   an SP write the decoder cannot size (`sub sp, rm` of an unknown rm, `mov sp, rm` that
//!   lowers it, a `sub` of SP into another register written back) makes the function's frame
//!   unknown, and the bound is refused. With the compiler's own figure (`.stack_sizes`, a
//!   build with `-Z emit-stack-sizes`) the two are compared
//!   ([`Elf::stack_sizes`]).
//! - **Calls.** `bl` is a call; a `b`, `b<cond>`, `cbz`/`cbnz` whose target is outside the
//!   function is a tail call (counted like a call, from the caller's full frame: an upper
//!   bound). `blx rm`, `bx rm` (rm not LR), `mov pc, rm` and `ldr pc` that is not a return are
//!   indirect: their targets are taken to be every function whose address (with the Thumb bit)
//!   appears in the image as a word (vtables, function pointers, literal pools) or is built
//!   by a `movw`/`movt` pair, which over-approximates every function pointer the program can
//!   form. `blx imm` (a switch to the Arm state, which an M-profile core does not have)
//!   refuses the bound.
//! - **Recursion.** A cycle in that graph (a function reachable from itself) has no static
//!   bound: it is reported (the functions on it) and the bound is refused, unless the caller
//!   states how often a cycle may be gone round ([`Analysis::bound`]'s `cycle_depth`); the
//!   bound then holds for that depth and is reported as conditional on it.
//! - **The panic handler.** Called from any bounds check, it is a leaf of the graph with a
//!   bound of its own (it formats the message and halts); a panic while it runs would enter
//!   it again without a bound, so that edge is left out and the bound assumes the handler's
//!   formatting does not panic (stated in its output).
//! - **Exceptions.** On top of the deepest path from reset, the deepest handler of the vector
//!   table (one level: the firmware masks interrupts; a fault can still be taken) plus the
//!   hardware's exception frame with the FPU's state, 26 words + 1 of alignment (108 B).

use std::collections::{BTreeMap, BTreeSet, HashMap};

/// The bytes the core pushes on an exception with an FPU context (lazy stacking reserves
/// the space): r0-r3, r12, lr, pc, xpsr, s0-s15, fpscr, reserved (26 words), and a word of
/// alignment to 8 bytes.
pub const EXCEPTION_FRAME: u32 = 27 * 4;

/// A function of the image.
#[derive(Clone, Debug)]
pub struct Function {
    /// The symbol (demangled where it is a Rust legacy symbol).
    pub name: String,
    /// Its first instruction's address (Thumb bit clear).
    pub addr: u32,
    /// Its size in bytes.
    pub size: u32,
    /// The bytes it lowers SP by (see the module's summary), or why that is unknown.
    pub frame: Result<u32, String>,
    /// Functions it calls directly (by address), tail calls included.
    pub calls: BTreeSet<u32>,
    /// Its indirect calls and jumps (their addresses).
    pub indirect: Vec<u32>,
}

/// An ELF32 little-endian image: its sections and symbols.
pub struct Elf {
    data: Vec<u8>,
    sections: Vec<Section>,
    symbols: Vec<Symbol>,
}

#[derive(Clone, Debug)]
struct Section {
    name: String,
    kind: u32,
    flags: u32,
    addr: u32,
    offset: u32,
    size: u32,
}

#[derive(Clone, Debug)]
struct Symbol {
    name: String,
    value: u32,
    size: u32,
    info: u8,
    shndx: u16,
}

const SHT_PROGBITS: u32 = 1;
const SHT_SYMTAB: u32 = 2;
const SHF_ALLOC: u32 = 2;
const SHF_EXECINSTR: u32 = 4;
const STT_FUNC: u8 = 2;

fn u16_at(d: &[u8], o: usize) -> Option<u16> {
    Some(u16::from_le_bytes(d.get(o..o + 2)?.try_into().ok()?))
}

fn u32_at(d: &[u8], o: usize) -> Option<u32> {
    Some(u32::from_le_bytes(d.get(o..o + 4)?.try_into().ok()?))
}

fn cstr(d: &[u8], o: usize) -> String {
    let end = d[o.min(d.len())..]
        .iter()
        .position(|b| *b == 0)
        .map_or(d.len(), |p| o + p);
    String::from_utf8_lossy(&d[o.min(end)..end]).into_owned()
}

impl Elf {
    /// Parses an ELF32 little-endian ARM image.
    pub fn parse(data: Vec<u8>) -> Result<Elf, String> {
        if data.get(..4) != Some(b"\x7fELF") || data.get(4) != Some(&1) || data.get(5) != Some(&1) {
            return Err("not an ELF32 little-endian file".into());
        }
        if u16_at(&data, 18) != Some(40) {
            return Err("not an ARM image (e_machine is not EM_ARM)".into());
        }
        let bad = || "truncated ELF".to_string();
        let shoff = u32_at(&data, 0x20).ok_or_else(bad)? as usize;
        let shentsize = u16_at(&data, 0x2e).ok_or_else(bad)? as usize;
        let shnum = u16_at(&data, 0x30).ok_or_else(bad)? as usize;
        let shstrndx = u16_at(&data, 0x32).ok_or_else(bad)? as usize;
        let mut raw = Vec::new();
        for i in 0..shnum {
            let o = shoff + i * shentsize;
            let f = |k: usize| u32_at(&data, o + 4 * k).ok_or_else(bad);
            raw.push((f(0)?, f(1)?, f(2)?, f(3)?, f(4)?, f(5)?, f(6)?));
        }
        let strtab_off = raw.get(shstrndx).ok_or_else(bad)?.4 as usize;
        let sections: Vec<Section> = raw
            .iter()
            .map(|&(name, kind, flags, addr, offset, size, _)| Section {
                name: cstr(&data, strtab_off + name as usize),
                kind,
                flags,
                addr,
                offset,
                size,
            })
            .collect();
        let mut symbols = Vec::new();
        if let Some(&(_, _, _, _, off, size, link)) = raw.iter().find(|s| s.1 == SHT_SYMTAB) {
            let str_off = raw.get(link as usize).ok_or_else(bad)?.4 as usize;
            for k in 0..size as usize / 16 {
                let o = off as usize + 16 * k;
                symbols.push(Symbol {
                    name: cstr(&data, str_off + u32_at(&data, o).ok_or_else(bad)? as usize),
                    value: u32_at(&data, o + 4).ok_or_else(bad)?,
                    size: u32_at(&data, o + 8).ok_or_else(bad)?,
                    info: *data.get(o + 12).ok_or_else(bad)?,
                    shndx: u16_at(&data, o + 14).ok_or_else(bad)?,
                });
            }
        }
        if symbols.is_empty() {
            return Err("no symbol table (a stripped image cannot be analyzed)".into());
        }
        Ok(Elf {
            data,
            sections,
            symbols,
        })
    }

    fn section(&self, name: &str) -> Option<&Section> {
        self.sections.iter().find(|s| s.name == name)
    }

    /// The loaded bytes at `addr..addr + len` (from the allocated PROGBITS sections).
    fn bytes(&self, addr: u32, len: u32) -> Option<&[u8]> {
        let s = self.sections.iter().find(|s| {
            s.kind == SHT_PROGBITS
                && s.flags & SHF_ALLOC != 0
                && addr >= s.addr
                && addr + len <= s.addr + s.size
        })?;
        let o = (s.offset + addr - s.addr) as usize;
        self.data.get(o..o + len as usize)
    }

    /// The compiler's frame sizes (`.stack_sizes`: pairs of a function's address and its
    /// frame in unsigned LEB128, what `-Z emit-stack-sizes` emits), by address; empty if the
    /// image has none.
    pub fn stack_sizes(&self) -> BTreeMap<u32, u32> {
        let mut out = BTreeMap::new();
        let Some(s) = self.section(".stack_sizes") else {
            return out;
        };
        let d = &self.data[s.offset as usize..(s.offset + s.size) as usize];
        let mut i = 0;
        while i + 4 <= d.len() {
            let addr = u32::from_le_bytes([d[i], d[i + 1], d[i + 2], d[i + 3]]) & !1;
            i += 4;
            let (mut v, mut shift) = (0u32, 0);
            while i < d.len() {
                let b = d[i];
                i += 1;
                v |= u32::from(b & 0x7f) << shift;
                shift += 7;
                if b & 0x80 == 0 {
                    break;
                }
            }
            out.insert(addr, v);
        }
        out
    }
}

/// The call graph of an image and what the bound needs.
pub struct Analysis {
    /// The functions, by address.
    pub functions: BTreeMap<u32, Function>,
    /// The functions whose address the image holds (the targets of an indirect call).
    pub address_taken: BTreeSet<u32>,
    /// The reset handler and the exception handlers (from the vector table).
    pub reset: u32,
    pub handlers: BTreeSet<u32>,
    /// The panic handler (`#[panic_handler]`, the symbol `rust_begin_unwind`), if linked:
    /// a leaf of the graph whose bound is its own (see [`Analysis::bound`]).
    pub panic_handler: Option<u32>,
    /// Functions taken as leaves of no stack (their callees not followed): what a bound
    /// `excluding` them leaves out ([`Analysis::cut`]).
    pub cut: BTreeSet<u32>,
}

/// A bound, with the path that attains it.
#[derive(Clone, Debug)]
pub struct Bound {
    /// Bytes of stack from the reset handler's entry (the initial SP) down.
    pub bytes: u32,
    /// The deepest path: (function, its frame), from the root.
    pub path: Vec<(String, u32)>,
    /// The deepest exception's share of `bytes` (its handler's bound and the hardware frame).
    pub exception: u32,
    /// Indirect call sites on paths from the root (their targets over-approximated).
    pub indirect_sites: usize,
    /// The cycles of the graph (each as the names on it), gone round at most `cycle_depth`
    /// times in the bound (none when there is none).
    pub cycles: Vec<Vec<String>>,
}

impl Analysis {
    /// Disassembles every function of `elf` (see the module's summary).
    pub fn of(elf: &Elf) -> Result<Analysis, String> {
        let vt = elf.section(".vector_table").ok_or("no .vector_table section")?;
        let words = |s: &Section| -> Vec<u32> {
            (0..s.size / 4)
                .filter_map(|k| u32_at(&elf.data, (s.offset + 4 * k) as usize))
                .collect()
        };
        let table = words(vt);
        let reset = table.get(1).ok_or("vector table too short")? & !1;
        let handlers: BTreeSet<u32> = table
            .iter()
            .skip(2)
            .filter(|w| **w & 1 == 1)
            .map(|w| w & !1)
            .collect();

        // Mapping symbols: where code ($t) and data ($d) start in the executable sections.
        let mut mapping: Vec<(u32, bool)> = elf
            .symbols
            .iter()
            .filter(|s| {
                s.name == "$t" || s.name.starts_with("$t.") || s.name == "$d" || s.name.starts_with("$d.")
            })
            .map(|s| (s.value & !1, s.name.starts_with("$d")))
            .collect();
        mapping.sort_unstable();
        let is_data = |a: u32| -> bool {
            match mapping.binary_search_by(|(x, _)| x.cmp(&a)) {
                Ok(i) => mapping[i].1,
                Err(0) => false,
                Err(i) => mapping[i - 1].1,
            }
        };
        let exec: Vec<&Section> = elf
            .sections
            .iter()
            .filter(|s| s.flags & SHF_EXECINSTR != 0 && s.kind == SHT_PROGBITS)
            .collect();
        let mut functions = BTreeMap::new();
        for s in &elf.symbols {
            if s.info & 0xf != STT_FUNC || s.size == 0 || s.shndx == 0 {
                continue;
            }
            let addr = s.value & !1;
            if !exec.iter().any(|e| addr >= e.addr && addr < e.addr + e.size) {
                continue;
            }
            functions.entry(addr).or_insert_with(|| Function {
                name: demangle(&s.name),
                addr,
                size: s.size,
                frame: Ok(0),
                calls: BTreeSet::new(),
                indirect: Vec::new(),
            });
        }
        let starts: BTreeSet<u32> = functions.keys().copied().collect();
        let mut address_taken = BTreeSet::new();
        // Words of the loaded image that are a function's address with the Thumb bit.
        // (Not the vector table's: the core enters those, no code calls them; they are the
        // exceptions, bounded apart.)
        for s in elf
            .sections
            .iter()
            .filter(|s| s.kind == SHT_PROGBITS && s.flags & SHF_ALLOC != 0 && s.name != ".vector_table")
        {
            for (k, w) in words(s).iter().enumerate() {
                let at = s.addr + 4 * k as u32;
                let in_code = s.flags & SHF_EXECINSTR != 0;
                if (!in_code || is_data(at)) && w & 1 == 1 && starts.contains(&(w & !1)) {
                    address_taken.insert(w & !1);
                }
            }
        }
        for f in functions.values_mut() {
            let code = elf
                .bytes(f.addr, f.size)
                .ok_or_else(|| format!("{}: not in the image", f.name))?;
            decode(f, code, &is_data, &starts, &mut address_taken);
        }
        let panic_handler = functions
            .values()
            .find(|f| f.name.ends_with("rust_begin_unwind"))
            .map(|f| f.addr);
        Ok(Analysis {
            functions,
            address_taken,
            reset,
            handlers,
            panic_handler,
            cut: BTreeSet::new(),
        })
    }

    /// Takes the functions whose name starts with one of `prefixes` as leaves of no stack:
    /// a bound without what they do (the caller states it). Returns their names.
    pub fn cut(&mut self, prefixes: &[String]) -> Vec<String> {
        let hit: Vec<(u32, String)> = self
            .functions
            .values()
            .filter(|f| prefixes.iter().any(|p| f.name.starts_with(p.as_str())))
            .map(|f| (f.addr, f.name.clone()))
            .collect();
        let mut names = Vec::new();
        for (a, n) in hit {
            self.cut.insert(a);
            names.push(n);
        }
        names
    }

    /// The name of the function at `addr`.
    pub fn name(&self, addr: u32) -> String {
        self.functions
            .get(&addr)
            .map_or_else(|| format!("{addr:#x}"), |f| f.name.clone())
    }

    /// The functions reachable from `root` (root included).
    pub fn reachable(&self, root: u32) -> BTreeSet<u32> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![root];
        while let Some(a) = todo.pop() {
            if !seen.insert(a) {
                continue;
            }
            todo.extend(self.successors(a));
        }
        seen
    }

    /// The callees of `a` (its indirect calls' targets over-approximated), but for the
    /// panic handler (`calls_panic` says whether it is one of them).
    fn successors(&self, a: u32) -> Vec<u32> {
        if self.cut.contains(&a) {
            return Vec::new();
        }
        let Some(f) = self.functions.get(&a) else {
            return Vec::new();
        };
        let mut v: Vec<u32> = f.calls.iter().copied().collect();
        if !f.indirect.is_empty() {
            v.extend(self.address_taken.iter().copied());
        }
        v.sort_unstable();
        v.dedup();
        v.retain(|s| Some(*s) != self.panic_handler);
        v
    }

    /// Whether `a` calls the panic handler (directly, or an indirect call could).
    fn calls_panic(&self, a: u32) -> bool {
        let Some(p) = self.panic_handler else {
            return false;
        };
        if self.cut.contains(&a) || self.cut.contains(&p) {
            return false;
        }
        self.functions.get(&a).is_some_and(|f| {
            f.calls.contains(&p) || !f.indirect.is_empty() && self.address_taken.contains(&p)
        })
    }

    /// The strongly connected components of the graph reachable from `root`, in the order
    /// Tarjan's algorithm closes them: every component after those it reaches.
    fn components(&self, root: u32) -> Vec<Vec<u32>> {
        let mut index: HashMap<u32, usize> = HashMap::new();
        let mut low: HashMap<u32, usize> = HashMap::new();
        let mut on: BTreeSet<u32> = BTreeSet::new();
        let mut stack: Vec<u32> = Vec::new();
        let mut out = Vec::new();
        let mut next = 0usize;
        let mut work: Vec<(u32, Vec<u32>, usize)> = vec![(root, self.successors(root), 0)];
        index.insert(root, next);
        low.insert(root, next);
        next += 1;
        stack.push(root);
        on.insert(root);
        while let Some((v, succ, i)) = work.last_mut() {
            let v = *v;
            if *i < succ.len() {
                let w = succ[*i];
                *i += 1;
                if let std::collections::hash_map::Entry::Vacant(e) = index.entry(w) {
                    e.insert(next);
                    low.insert(w, next);
                    next += 1;
                    stack.push(w);
                    on.insert(w);
                    let s = self.successors(w);
                    work.push((w, s, 0));
                } else if on.contains(&w) {
                    let lw = index[&w].min(low[&v]);
                    low.insert(v, lw);
                }
                continue;
            }
            work.pop();
            if let Some((u, _, _)) = work.last() {
                let lu = low[u].min(low[&v]);
                low.insert(*u, lu);
            }
            if low[&v] == index[&v] {
                let mut comp = Vec::new();
                while let Some(w) = stack.pop() {
                    on.remove(&w);
                    comp.push(w);
                    if w == v {
                        break;
                    }
                }
                comp.sort_unstable();
                out.push(comp);
            }
        }
        out
    }

    /// The components with a cycle (more than one function, or one that calls itself).
    fn is_cycle(&self, comp: &[u32]) -> bool {
        comp.len() > 1 || comp.first().is_some_and(|a| self.successors(*a).contains(a))
    }

    /// The bound from `root` (the reset handler with `None`), plus the deepest exception.
    /// A cycle is refused unless `cycle_depth` (k) says how often a function may be on the
    /// stack at once: a path through a cycle's functions then takes at most k times the sum
    /// of their frames before it leaves them (an upper bound of any path with at most k
    /// activations of each).
    pub fn bound(&self, root: Option<u32>, cycle_depth: Option<u32>) -> Result<Bound, String> {
        let root = root.unwrap_or(self.reset);
        // The panic handler first: its own bound (a panic while it runs would enter it
        // again, without a bound: the graph leaves that edge out, and the bound assumes
        // the handler's formatting does not panic), then a leaf of every caller.
        let panic_bound = match self.panic_handler {
            Some(p) => self.bound_from(p, cycle_depth, 0)?.0,
            None => 0,
        };
        let (bytes, path, cycles) = self.bound_from(root, cycle_depth, panic_bound)?;
        let mut exception = 0u32;
        for &h in &self.handlers {
            let (b, _, _) = self.bound_from(h, cycle_depth, panic_bound)?;
            exception = exception.max(b + EXCEPTION_FRAME);
        }
        let indirect_sites = self
            .reachable(root)
            .iter()
            .filter_map(|a| self.functions.get(a))
            .map(|f| f.indirect.len())
            .sum();
        Ok(Bound {
            bytes: bytes + exception,
            path,
            exception,
            indirect_sites,
            cycles,
        })
    }

    #[allow(clippy::type_complexity)]
    fn bound_from(
        &self,
        root: u32,
        cycle_depth: Option<u32>,
        panic_bound: u32,
    ) -> Result<(u32, Vec<(String, u32)>, Vec<Vec<String>>), String> {
        let comps = self.components(root);
        let cycles: Vec<&Vec<u32>> = comps.iter().filter(|c| self.is_cycle(c)).collect();
        let names = |c: &[u32]| c.iter().map(|a| self.name(*a)).collect::<Vec<_>>();
        if !cycles.is_empty() && cycle_depth.is_none() {
            let list: Vec<String> = cycles.iter().map(|c| names(c).join(", ")).collect();
            return Err(format!(
                "recursion: {} cycle(s) in the call graph, no static bound (give --cycle-depth): {}",
                cycles.len(),
                list.join("; ")
            ));
        }
        let k = cycle_depth.unwrap_or(1).max(1);
        for a in self.reachable(root) {
            if let Some(Err(why)) = self.functions.get(&a).map(|f| &f.frame) {
                return Err(format!("{}: {why}", self.name(a)));
            }
        }
        // Per component, in Tarjan's order (callees first): its bound and the component
        // the deepest path leaves it for.
        let mut comp_of: HashMap<u32, usize> = HashMap::new();
        for (i, c) in comps.iter().enumerate() {
            for a in c {
                comp_of.insert(*a, i);
            }
        }
        // (bound, the next component on the deepest path, whether it leaves for the panic
        // handler instead)
        let mut best: Vec<(u32, Option<usize>, bool)> = Vec::with_capacity(comps.len());
        for (i, c) in comps.iter().enumerate() {
            let own: u32 = if self.is_cycle(c) {
                self.cycle_bound(c, k)
            } else {
                self.frame(c[0])
            };
            let mut exit: (u32, Option<usize>) = (0, None);
            let mut panics = false;
            for a in c {
                panics |= self.calls_panic(*a);
                for s in self.successors(*a) {
                    let j = comp_of[&s];
                    if j != i && (exit.1.is_none() || best[j].0 > exit.0) {
                        exit = (best[j].0, Some(j));
                    }
                }
            }
            let to_panic = panics && panic_bound > exit.0;
            if to_panic {
                exit = (panic_bound, None);
            }
            best.push((own + exit.0, exit.1, to_panic));
        }
        let mut path = Vec::new();
        let mut at = Some(comp_of[&root]);
        while let Some(i) = at {
            let c = &comps[i];
            if self.is_cycle(c) {
                let own = self.cycle_bound(c, k);
                path.push((
                    format!(
                        "{k} x the cycle of {} functions: {}",
                        c.len(),
                        names(c).join(", ")
                    ),
                    own,
                ));
            } else {
                path.push((self.name(c[0]), self.frame(c[0])));
            }
            if best[i].2 {
                path.push((
                    "the panic handler (its report: a bound of its own)".to_string(),
                    panic_bound,
                ));
            }
            at = best[i].1;
        }
        let cycles = cycles.iter().map(|c| names(c)).collect();
        Ok((best[comp_of[&root]].0, path, cycles))
    }

    /// The most stack a path through the cycle `c` takes before it leaves it, if no function
    /// of it is active more than `k` times at once. Two bounds, the smaller taken: k times
    /// the sum of its frames (each function at most k times on the path), and, with the
    /// edges of a depth-first search from its first function split into the back edges (to a
    /// function on the search's stack) and the rest (a DAG): (k T + 1) L, T the number of
    /// distinct targets of back edges (each entered at most k times, so at most k T back
    /// edges on the path) and L the deepest path of the DAG (what the path takes between two
    /// back edges).
    fn cycle_bound(&self, c: &[u32], k: u32) -> u32 {
        let members: BTreeSet<u32> = c.iter().copied().collect();
        let succ = |a: u32| -> Vec<u32> {
            self.successors(a)
                .into_iter()
                .filter(|s| members.contains(s))
                .collect()
        };
        let mut back: BTreeSet<(u32, u32)> = BTreeSet::new();
        let mut state: HashMap<u32, u8> = HashMap::new(); // 1 on the stack, 2 done
        let mut work: Vec<(u32, Vec<u32>, usize)> = vec![(c[0], succ(c[0]), 0)];
        state.insert(c[0], 1);
        while let Some((v, s, i)) = work.last_mut() {
            let v = *v;
            if *i < s.len() {
                let w = s[*i];
                *i += 1;
                match state.get(&w) {
                    Some(1) => {
                        back.insert((v, w));
                    }
                    Some(_) => {}
                    None => {
                        state.insert(w, 1);
                        let sw = succ(w);
                        work.push((w, sw, 0));
                    }
                }
                continue;
            }
            state.insert(v, 2);
            work.pop();
        }
        // The deepest path of the DAG (members' edges less the back edges), from each member.
        let mut deep: HashMap<u32, u32> = HashMap::new();
        for &start in c {
            let mut work: Vec<(u32, Vec<u32>, usize)> = Vec::new();
            if deep.contains_key(&start) {
                continue;
            }
            let dag =
                |a: u32| -> Vec<u32> { succ(a).into_iter().filter(|w| !back.contains(&(a, *w))).collect() };
            work.push((start, dag(start), 0));
            while let Some((v, s, i)) = work.last_mut() {
                let v = *v;
                if *i < s.len() {
                    let w = s[*i];
                    *i += 1;
                    if !deep.contains_key(&w) {
                        let dw = dag(w);
                        work.push((w, dw, 0));
                    }
                    continue;
                }
                let below = dag(v)
                    .iter()
                    .filter_map(|w| deep.get(w))
                    .copied()
                    .max()
                    .unwrap_or(0);
                deep.insert(v, self.frame(v) + below);
                work.pop();
            }
        }
        let l = deep.values().copied().max().unwrap_or(0);
        let targets: BTreeSet<u32> = back.iter().map(|(_, w)| *w).collect();
        let by_back_edges = (k * targets.len() as u32 + 1).saturating_mul(l);
        let by_frames = k * c.iter().map(|a| self.frame(*a)).sum::<u32>();
        by_back_edges.min(by_frames)
    }

    fn frame(&self, a: u32) -> u32 {
        self.functions
            .get(&a)
            .and_then(|f| f.frame.clone().ok())
            .unwrap_or(0)
    }
}

/// ThumbExpandImm of a 12-bit modified immediate (i:imm3:imm8).
fn thumb_expand_imm(imm12: u32) -> u32 {
    let imm8 = imm12 & 0xff;
    match imm12 >> 8 {
        0 => imm8,
        1 => imm8 << 16 | imm8,
        2 => imm8 << 24 | imm8 << 8,
        3 => imm8 << 24 | imm8 << 16 | imm8 << 8 | imm8,
        _ => (0x80 | (imm12 & 0x7f)).rotate_right(imm12 >> 7),
    }
}

/// Walks a function's instructions: its frame, its direct and indirect calls, the function
/// addresses it builds with movw/movt.
fn decode(
    f: &mut Function,
    code: &[u8],
    is_data: &dyn Fn(u32) -> bool,
    starts: &BTreeSet<u32>,
    address_taken: &mut BTreeSet<u32>,
) {
    let (start, end) = (f.addr, f.addr + f.size);
    let inside = move |t: u32| t >= start && t < end;
    let mut frame = 0u32;
    let mut unknown: Option<String> = None;
    // movw/movt: the last 16-bit halves written to each register.
    let mut lo: [Option<u32>; 16] = [None; 16];
    let mut full: [Option<u32>; 16] = [None; 16];
    let mut off = 0usize;
    while off + 2 <= code.len() {
        let pc = f.addr + off as u32;
        if is_data(pc) {
            off += 2;
            continue;
        }
        let hw1 = u32::from(u16::from_le_bytes([code[off], code[off + 1]]));
        let wide = matches!(hw1 >> 11, 0b11101..=0b11111);
        if wide && off + 4 > code.len() {
            break;
        }
        let hw2 = if wide {
            u32::from(u16::from_le_bytes([code[off + 2], code[off + 3]]))
        } else {
            0
        };
        let call = |t: u32, f: &mut Function| {
            if !inside(t) {
                f.calls.insert(t);
            }
        };
        if !wide {
            if hw1 & 0xfe00 == 0xb400 {
                // push {rlist[, lr]}
                frame += 4 * ((hw1 & 0xff).count_ones() + (hw1 >> 8 & 1));
            } else if hw1 & 0xff80 == 0xb080 {
                // sub sp, #imm7 * 4
                frame += (hw1 & 0x7f) * 4;
            } else if hw1 & 0xff87 == 0x4780 {
                // blx rm
                f.indirect.push(pc);
            } else if hw1 & 0xff87 == 0x4700 {
                // bx rm: a return through lr, else an indirect jump
                if (hw1 >> 3) & 0xf != 14 {
                    f.indirect.push(pc);
                }
            } else if hw1 & 0xff87 == 0x4687 {
                // mov pc, rm
                f.indirect.push(pc);
            } else if hw1 & 0xff87 == 0x4685 {
                // mov sp, rm: restores SP (an epilogue) unless it lowers it, which the
                // code here never does; an SP the decoder cannot follow.
                // (Restoring from the frame pointer r7 is the epilogue's form.)
                if (hw1 >> 3) & 0xf != 7 {
                    unknown.get_or_insert_with(|| format!("mov sp, r{} at {pc:#x}", (hw1 >> 3) & 0xf));
                }
            } else if hw1 & 0xff87 == 0x4485 {
                // add sp, rm: SP moved by a register (a frame is not sized so).
                unknown.get_or_insert_with(|| format!("add sp, r{} at {pc:#x}", (hw1 >> 3) & 0xf));
            } else if hw1 & 0xf800 == 0xe000 {
                // b (T2)
                let imm = ((hw1 & 0x7ff) << 21) as i32 >> 20;
                call(pc.wrapping_add(4).wrapping_add(imm as u32), f);
            } else if hw1 & 0xf000 == 0xd000 && (hw1 >> 8) & 0xf < 0xe {
                // b<cond> (T1)
                let imm = ((hw1 & 0xff) << 24) as i32 >> 23;
                call(pc.wrapping_add(4).wrapping_add(imm as u32), f);
            } else if hw1 & 0xf500 == 0xb100 {
                // cbz / cbnz
                let imm = ((hw1 >> 9) & 1) << 6 | ((hw1 >> 3) & 0x1f) << 1;
                call(pc + 4 + imm, f);
            }
            off += 2;
            continue;
        }
        let op = hw1 & 0xf800 == 0xf000 && hw2 & 0x8000 == 0x8000;
        if op {
            // Branches: b.w (T4), bl, blx, b<cond>.w (T3).
            let s = (hw1 >> 10) & 1;
            let (j1, j2) = ((hw2 >> 13) & 1, (hw2 >> 11) & 1);
            match hw2 & 0xd000 {
                0xd000 | 0x9000 => {
                    let (i1, i2) = (!(j1 ^ s) & 1, !(j2 ^ s) & 1);
                    let imm =
                        (s << 24 | i1 << 23 | i2 << 22 | (hw1 & 0x3ff) << 12 | (hw2 & 0x7ff) << 1) as i32;
                    let imm = (imm << 7) >> 7;
                    let t = pc.wrapping_add(4).wrapping_add(imm as u32);
                    if hw2 & 0xd000 == 0xd000 {
                        f.calls.insert(t);
                    } else {
                        call(t, f);
                    }
                }
                0xc000 => {
                    unknown.get_or_insert_with(|| format!("blx to the Arm state at {pc:#x}"));
                }
                _ if hw2 & 0xd000 == 0x8000 && (hw1 >> 6) & 0xf < 0xe => {
                    let imm =
                        (s << 20 | j2 << 19 | j1 << 18 | (hw1 & 0x3f) << 12 | (hw2 & 0x7ff) << 1) as i32;
                    let imm = (imm << 11) >> 11;
                    call(pc.wrapping_add(4).wrapping_add(imm as u32), f);
                }
                _ => {}
            }
        } else if hw1 == 0xe92d {
            // push.w {rlist} (stmdb sp!)
            frame += 4 * (hw2 & 0x5fff).count_ones();
        } else if hw1 == 0xf84d && hw2 & 0x0f00 == 0x0d00 {
            // str.w rt, [sp, #-imm8]!
            frame += hw2 & 0xff;
        } else if hw1 == 0xe96d {
            // strd rt, rt2, [sp, #-imm8 * 4]!
            frame += 4 * (hw2 & 0xff);
        } else if hw1 & 0xffbf == 0xed2d && (hw2 & 0x0e00) == 0x0a00 {
            // vpush {d...} / {s...}: imm8 words
            frame += 4 * (hw2 & 0xff);
        } else if hw1 & 0xfbef == 0xf1ad && hw2 & 0x8f00 == 0x0d00 {
            // sub.w sp, sp, #const (T2, modified immediate)
            let imm12 = ((hw1 >> 10) & 1) << 11 | ((hw2 >> 12) & 7) << 8 | (hw2 & 0xff);
            frame += thumb_expand_imm(imm12);
        } else if hw1 & 0xfbff == 0xf2ad && hw2 & 0x8f00 == 0x0d00 {
            // subw sp, sp, #imm12 (T4)
            frame += ((hw1 >> 10) & 1) << 11 | ((hw2 >> 12) & 7) << 8 | (hw2 & 0xff);
        } else if hw1 == 0xebad && hw2 & 0x8f00 == 0x0d00 {
            // sub.w sp, sp, rm (shift 0): rm from movw/movt
            let rm = (hw2 & 0xf) as usize;
            match (hw2 & 0x70f0, full[rm]) {
                (0, Some(v)) => frame += v,
                _ => {
                    unknown
                        .get_or_insert_with(|| format!("sub sp, sp, r{rm} of an unknown value at {pc:#x}"));
                }
            }
        } else if hw1 & 0xfbf0 == 0xf240 || hw1 & 0xfbf0 == 0xf2c0 {
            // movw / movt rd, #imm16
            let rd = ((hw2 >> 8) & 0xf) as usize;
            let imm = (hw1 & 0xf) << 12 | ((hw1 >> 10) & 1) << 11 | ((hw2 >> 12) & 7) << 8 | (hw2 & 0xff);
            if hw1 & 0xfbf0 == 0xf240 {
                lo[rd] = Some(imm);
                full[rd] = Some(imm);
            } else if let Some(l) = lo[rd] {
                let v = imm << 16 | l;
                full[rd] = Some(v);
                if v & 1 == 1 && starts.contains(&(v & !1)) {
                    address_taken.insert(v & !1);
                }
            }
        } else if hw1 & 0xfff0 == 0xf8d0 && hw2 >> 12 == 0xf {
            // ldr.w pc, [rn, #imm12]: an indirect jump (a table or a pointer)
            f.indirect.push(pc);
        } else if hw1 & 0xfff0 == 0xf850 && hw2 >> 12 == 0xf {
            // ldr.w pc, [rn, #+-imm8]{!} / [rn, rm]: a return if it pops from SP
            if !(hw1 & 0xf == 13 && hw2 & 0x0f00 == 0x0b00) {
                f.indirect.push(pc);
            }
        }
        off += 4;
    }
    f.frame = match unknown {
        Some(why) => Err(why),
        None => Ok(frame),
    };
}

/// A Rust symbol (legacy or v0 mangling) as its path without the hash; others unchanged.
pub fn demangle(s: &str) -> String {
    format!("{:#}", rustc_demangle::demangle(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Little-endian halfwords as the bytes of a function.
    fn code(halfwords: &[u16]) -> Vec<u8> {
        halfwords.iter().flat_map(|h| h.to_le_bytes()).collect()
    }

    fn function(addr: u32, bytes: &[u8]) -> Function {
        Function {
            name: "f".into(),
            addr,
            size: bytes.len() as u32,
            frame: Ok(0),
            calls: BTreeSet::new(),
            indirect: Vec::new(),
        }
    }

    /// The frame is every SP-lowering instruction summed, and the calls come out: a prologue
    /// as the compiler writes it (push {r4, r5, r7, lr}; push.w {r8-r11}; vpush {d8-d15};
    /// sub.w sp, #9024; sub sp, #16), a bl, a blx, a tail call and a branch inside.
    #[test]
    fn the_decoder_sizes_a_prologue_and_finds_the_calls() {
        let bytes = code(&[
            0xb5b0, // push {r4, r5, r7, lr}: 16
            0xe92d, 0x0f00, // push.w {r8, r9, r10, r11}: 16
            0xed2d, 0x8b10, // vpush {d8-d15}: 64
            0xf5ad, 0x5d0d, // sub.w sp, sp, #9024
            0xb084, // sub sp, #16
            0xf030, 0xf891, // bl at 0x410 (to 0x410 + 4 + 196898)
            0x47c8, // blx r9 at 0x414
            0xe7fa, // b at 0x416 back to 0x40e (inside: not a call)
            0xb001, // add sp, #4 (raises SP: not counted)
            0xbdb0, // pop {r4, r5, r7, pc}: a return
        ]);
        let mut f = function(0x400, &bytes);
        let mut taken = BTreeSet::new();
        decode(&mut f, &bytes, &|_| false, &BTreeSet::new(), &mut taken);
        assert_eq!(f.frame, Ok(16 + 16 + 64 + 9024 + 16));
        assert_eq!(
            f.calls.iter().copied().collect::<Vec<_>>(),
            vec![0x410 + 4 + 196_898]
        );
        assert_eq!(f.indirect, vec![0x414]);
        // The same b, 32 bytes back instead of 8, leaves the function: a tail call.
        let mut tail = bytes.clone();
        tail[22..24].copy_from_slice(&0xe7f0u16.to_le_bytes());
        let mut g = function(0x400, &tail);
        decode(&mut g, &tail, &|_| false, &BTreeSet::new(), &mut taken);
        assert!(g.calls.contains(&(0x416 + 4 - 32)), "{:?}", g.calls);
    }

    /// An SP lowered by a register the decoder cannot follow refuses the frame; one loaded
    /// by movw/movt is summed.
    #[test]
    fn an_sp_lowered_by_an_unknown_register_refuses_the_frame() {
        // movw r4, #0x2345; movt r4, #1; sub.w sp, sp, r4
        let known = code(&[0xf242, 0x3445, 0xf2c0, 0x0401, 0xebad, 0x0d04]);
        let mut f = function(0, &known);
        decode(&mut f, &known, &|_| false, &BTreeSet::new(), &mut BTreeSet::new());
        assert_eq!(f.frame, Ok(0x1_2345));
        // sub.w sp, sp, r5 with r5 unknown
        let unknown = code(&[0xebad, 0x0d05]);
        let mut g = function(0, &unknown);
        decode(
            &mut g,
            &unknown,
            &|_| false,
            &BTreeSet::new(),
            &mut BTreeSet::new(),
        );
        assert!(g.frame.is_err(), "{:?}", g.frame);
    }

    /// The modified immediates of sub.w sp, sp, #imm.
    #[test]
    fn thumb_modified_immediates() {
        assert_eq!(thumb_expand_imm(0x0ab), 0xab);
        assert_eq!(thumb_expand_imm(0x1ab), 0x00ab_00ab);
        assert_eq!(thumb_expand_imm(0x3ab), 0xabab_abab);
        // 9024 = 0x2340 = 0x8d rotated right by 26: i:imm3:imm8 = 0b1101_0000_1101 (0xd0d)
        assert_eq!(thumb_expand_imm(0xd0d), 9024);
    }
}
